#pragma once
// Matrix-free geometric multigrid for the pressure system on the liquid cells
// (McAdams, Sifakis & Teran 2010): the operator is applied from coefficient
// fields on the grid, never assembled; one V-cycle is the preconditioner of
// PETSc's CG (a PCSHELL, pressure.cpp) and the fine level's stencil is CG's
// operator (a MATSHELL).
#include <array>
#include <functional>
#include <memory>
#include <vector>

#include "decomposition/decomposition.hpp"
#include "src/grid/field.hpp"

namespace ghostflip::pressure {

using decomposition::Decomposition;
using grid::Field;

/// A cell's role in the pressure system on a level.
enum class CellRole : char {
  None = 0,     ///< no equation and no boundary value (sealed in a solid, or empty of both)
  Unknown = 1,  ///< a row of the system (liquid with an open face)
  Air = 2,      ///< the free surface's Dirichlet side: p = 0 (air with an open face)
};

struct MultigridOptions {
  int sweeps = 2;         ///< red-black Gauss-Seidel sweeps before and after each coarse correction
  int coarse_sweeps = 0;  ///< sweeps on the coarsest level each way (0: twice its largest extent, at most 16)
  int max_levels = 12;
  int min_cells = 4;  ///< stop coarsening before an axis would have fewer global cells than this
  /// Agglomeration: where several ranks share the levels, the first coarse
  /// level of at most this many cells (all ranks together) is gathered onto
  /// every rank, and the cycle goes on below it there, on each rank alike,
  /// without messages (0: only the coarsest is gathered).
  int gather_cells = 4096;
  /// The smallest ghost-fluid fraction of a coarse face to air (the fine
  /// level's -pressure_theta_min).
  double theta_min = 1e-2;
};

/// FineOperator::fraction's unit: 1 / 255.
inline constexpr double kFractionScale = 255;

/// The fine level: the system A x = b over the unknown cells, A x = d x -
/// sum over faces of c x_neighbour, in the cell layout of `dec`.
struct FineOperator {
  Field diag;                     ///< A_ii on unknown cells (ghost-fluid free surface included), 0 elsewhere
  std::array<Field, 3> coupling;  ///< [a](i,j,k): -A between (i,j,k)-e_a and (i,j,k), both unknown; 0 otherwise
  /// The same in float, used instead where set: exact when the couplings
  /// are the face weights themselves (floats), i.e. without a density, and
  /// 12 bytes per box cell fewer.
  std::array<grid::BasicField<float>, 3> coupling_f;
  /// open(a, j, k, i0, i1, out): out[i - i0] = the coefficient of the low
  /// face of cell (i,j,k) along axis a for i0 <= i < i1, w / (rho/rho0),
  /// whatever its sides are (for the coarse levels; read on owned faces only
  /// while the levels are built). A row per call: level 1 reads 12 fine
  /// faces per coarse cell; with a call per face (and the children read
  /// cell by cell) the coarse levels took nearly as long to build as the
  /// whole fine level (docs/performance.md).
  std::function<void(int, int, int, int, int, double*)> open;
  grid::BasicField<char> role;  ///< CellRole of each owned cell
  /// The liquid fraction of each owned cell along the free surface's
  /// normal, in 255ths (kFractionScale; a byte per cell, the levels need no
  /// finer): 1 for an unknown whose faces to air all have theta >= 1/2,
  /// 1/2 + theta below; 1/2 - d/dx for air d from the surface (for the
  /// coarse levels' free surface, Multigrid's class comment; required).
  grid::BasicField<unsigned char> fraction;
};

/// Not collective unless said. Levels are built once per system (the liquid
/// changes every substep); the V-cycle is a fixed symmetric linear map, so
/// CG's theory holds: red-black sweeps in one order before the coarse
/// correction and in the reverse order after, restriction R with the
/// [1 3 3 1]/8 stencil per axis and prolongation 8 R^T (trilinear), the
/// coarsest level solved by a fixed number of sweeps each way.
class Multigrid {
 public:
  /// Collective: builds the coarse levels (their decompositions and
  /// operators). The free surface is coarsened by its liquid fraction: a
  /// coarse cell's fraction F is the mean of its children's (solids left
  /// out); it is an unknown where F > 1/2 and a child is one, else air where
  /// a child is air or an unknown, else none. A coarse face from an unknown
  /// to air takes the ghost-fluid fraction theta = F_unknown - 1/2 + F_air
  /// (the liquid beyond the unknown's centre along the face's normal, in
  /// coarse cells; clamped to [theta_min, 1]), so the coarse surface stays
  /// where the fine one is, to a fraction of a coarse cell. (McAdams et
  /// al.'s rule, a coarse cell with any air child is air and its faces to
  /// air have theta 1, moves the coarse surface inward by up to a fine cell
  /// per level: the iterations then grew 1.58x from 32^3 to 128^3,
  /// docs/performance.md.) A coarse face's coefficient is the mean of its 4
  /// fine faces' over 4, the Galerkin scaling of a Laplacian with twice the
  /// spacing (R A P ~ A_2h / 4 for A ~ -h^2 div grad).
  /// coarse: the coarse levels' decompositions, [l] for level l + 1 (null:
  /// the grid does not halve further); made here where missing and reused
  /// by the next system on the same grid.
  struct CoarseGrids {
    std::vector<std::unique_ptr<Decomposition>> levels;
    /// The gathered level's grid whole on each rank (Scope::Self), where
    /// several ranks share the levels, and the grids of its own levels.
    std::unique_ptr<Decomposition> replica;
    std::unique_ptr<CoarseGrids> below;
  };
  Multigrid(const Decomposition& dec, FineOperator fine, CoarseGrids& coarse, const MultigridOptions& options = {});
  ~Multigrid();
  Multigrid(const Multigrid&) = delete;
  Multigrid& operator=(const Multigrid&) = delete;

  /// Levels of this multigrid (where several ranks share them, the
  /// distributed ones down to the gathered level; the replica's are its own).
  int levels() const { return static_cast<int>(levels_.size()); }
  /// Owned unknown cells of the fine level in the for_each order of the
  /// owned box: the rows of this rank, numbered 0..rows()-1.
  long long rows() const { return rows_; }

  /// y = A x over the rows (compact arrays of rows() values). Collective
  /// (x's halo).
  void apply(const double* x, double* y);
  /// z = B r: one V-cycle from a zero guess. Collective.
  void precondition(const double* r, double* z);

 private:
  /// A run of owned unknown cells (i0 .. i0 + len - 1, j, k) along x: the
  /// kernels loop over runs, so that they touch the liquid only, in memory
  /// order, without an index per cell.
  struct Run {
    int idx;  ///< linear index of (i0, j, k) in the level's fields
    int row;  ///< fine level: the compact row of (i0, j, k); coarse: unused
    short i0, j, k, len;
    /// The run's plane is the ghosted box's first or last along z, where a
    /// neighbour's linear index would leave the array; elsewhere a missing
    /// neighbour (a wall) wraps to another row of the box, whose coupling
    /// is 0, so the unchecked stencil is exact there.
    bool edge;
    /// None of the 8 cells that prolong to each cell of the run (corners())
    /// is a solid: the transfers take them at fixed offsets from the parent
    /// (set once the coarse level exists).
    bool regular = false;
    /// The run holds a cell next to another rank's (across a face of the
    /// owned box that is not a wall): its cells are sent, and read ghosts.
    /// The kernels do these runs apart from the others, so that the halo
    /// exchange runs while they work on the rest (sweep(), apply()).
    bool border = false;
  };
  struct Level {
    const Decomposition* dec = nullptr;
    Field d;
    std::array<Field, 3> c, open;               ///< open: coarse levels only
    std::array<grid::BasicField<float>, 3> cf;  ///< the couplings, where float_c
    bool float_c = false;
    Field role;  ///< CellRole as a double (halo exchanged); coarse levels only
    Field frac;  ///< the liquid fraction (halo exchanged); coarse levels only, while they are built
    Field x, b;
    std::vector<Run> runs;  ///< owned unknown cells
    long long cells = 0;    ///< owned unknown cells
  };
  /// The role of cell (i,j,k) of level l (owned or ghost).
  CellRole role(const Level& l, int level, int i, int j, int k) const;
  /// The same at linear index m of the level's fields (every field of a
  /// level, and the fine level's roles and fractions, share one box).
  CellRole role_at(const Level& l, int level, long long m) const;
  /// The liquid fraction of cell (i,j,k) of level l (FineOperator::fraction).
  double fraction(const Level& l, int level, int i, int j, int k) const;
  double fraction_at(const Level& l, int level, long long m) const;
  void build_coarse(int level);
  /// Splits the runs of level - 1 where Run::regular changes.
  void mark_regular(int level);
  void list_cells(Level& l, int level);
  /// Appends the runs of the owned cells where unknown(i, j, k) holds (and
  /// marks the border ones).
  template <class P>
  void scan_runs(Level& l, P&& unknown);
  /// Which ghosts a half-sweep refreshes: the face neighbours' (the next
  /// sweep's 7-point stencil reads no other), all of them (the last sweep
  /// of a coarse level, whose x the prolongation's corners read), or none
  /// (the fine level's last, whose x leaves the cycle through the owned
  /// rows: the next read of that field, apply()'s or the next cycle's,
  /// writes and exchanges it first).
  enum class SweepHalo { Faces, Whole, None };
  /// One half-sweep of red-black Gauss-Seidel over the cells with (i + j +
  /// k) % 2 == colour; from_zero: the first of a V-cycle, x = 0 everywhere
  /// before it (the neighbours are not read).
  void sweep(Level& l, int colour, bool from_zero = false, SweepHalo refresh = SweepHalo::Faces);
  /// The coarse cells (linear indices in `coarse`, level `level`) whose
  /// values prolong to fine cell (i,j,k), and their 8 weights; false where
  /// a solid corner fell back to the parent.
  bool corners(const Level& coarse, int level, int i, int j, int k, long long* idx, double* w) const;
  void restrict_to(const Level& fine, Level& coarse, int level) const;
  void prolong_from(const Level& coarse, Level& fine, int level) const;
  void vcycle(int level);
  /// The coarsest level's sweeps (solve_coarsest: on the level itself, or
  /// one V-cycle of the replica where several ranks share the levels).
  void sweep_coarsest(Level& l);
  void solve_coarsest(Level& l);
  /// Gathers the last level (its cells' roles, diagonals, couplings and
  /// face coefficients) onto every rank as the fine level of a multigrid of
  /// its own (the replica). Collective.
  void build_replica(const Decomposition& grid, CoarseGrids& below);

  MultigridOptions opt_;
  std::function<void(int, int, int, int, int, double*)> fine_open_;
  grid::BasicField<unsigned char> fine_fraction_;
  grid::BasicField<char> fine_role_;
  std::vector<Level> levels_;
  /// The last distributed level and all below it on every rank: their
  /// sweeps and transfers need messages to the neighbours about ten times
  /// per level and cycle, each around little work (the latency that made
  /// the cycle on 2 ranks slower than on 1 at 32^3); gathered, they need
  /// one allgather of the right-hand side and are repeated on every rank.
  std::unique_ptr<Multigrid> replica_;
  std::vector<long long> replica_cells_;  ///< the replica's linear index of each gathered unknown, in rank order
  /// Each rank's bytes of the right-hand side gathered each cycle (its
  /// listed unknowns), known from the build's gather: the cycle's gather
  /// needs no exchange of counts.
  std::vector<int> replica_counts_;
  long long rows_ = 0;
};

}  // namespace ghostflip::pressure
