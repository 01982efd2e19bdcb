#pragma once
// Pressure projection: one SPD system over the liquid cells only,
// variational solid weights (Batty et al. 2007) and the ghost-fluid free
// surface (Gibou et al. 2002; Enright et al. 2003), solved by PETSc KSP under
// the options prefix "pressure_": by default CG with the matrix-free
// multigrid V-cycle (multigrid.hpp) and the operator as a stencil, otherwise
// the assembled matrix with any PETSc preconditioner.
#include <functional>
#include <memory>
#include <string>

#include "decomposition/decomposition.hpp"
#include "src/core/error.hpp"
#include "src/grid/mac.hpp"
#include "src/pressure/multigrid.hpp"
#include "src/solids/solids.hpp"

namespace ghostflip::pressure {

using decomposition::Decomposition;
using grid::Field;
using grid::MacField;
using solids::FaceWeights;

struct ProjectionStats {
  int iterations = 0;
  long long unknowns = 0;  ///< global liquid cells
  double residual = 0;
  bool singular = false;    ///< no free surface: constant null space removed
  long long separated = 0;  ///< container-wall faces the liquid separated from (global; SeparatingWalls)
};

/// Container walls that push the liquid but do not pull it. At each wall
/// face one of two holds: contact (u . n = 0, the wall's pressure >= 0) or
/// separation (the liquid leaves the wall, which exerts no pressure); an
/// active set lagged one substep decides which. A wall face of a liquid
/// cell lets the liquid go (its flux is the liquid's own velocity there,
/// after P2G and the forces) when that velocity leaves the wall, the cell's
/// previous q is at most q_hold (the wall was not pushing), the cell has an
/// open face to air and no solid cuts it (separate_walls says why). A held
/// face whose wall would have to pull is what kept single particles and
/// films on the ceiling for seconds (docs/volume.md). Every other wall face
/// holds u . n = 0.
struct SeparatingWalls {
  double q_hold = 0;  ///< scaled pressure p dt / rho below which a wall does not hold its liquid cell
};

class PressureSolver {
 public:
  /// Collective. Reads the options -pressure_theta_min (default 0.01, the
  /// smallest ghost-fluid fraction), -pressure_pc_type (mfmg, the default:
  /// the matrix-free V-cycle, with -pressure_mfmg_sweeps, _levels and
  /// _coarse_sweeps; mg: PETSc's PCMG on the DMDA hierarchy; any other PETSc
  /// type on the assembled matrix, bjacobi with ICC in its blocks); the KSP
  /// (CG) takes every other -pressure_ option at each solve
  /// (KSPSetFromOptions). Throws core::InputError for a bad option value.
  /// prefix: the options prefix of the solver and its KSP ("pressure_" for
  /// the projection; "-<prefix>theta_min" etc.); rtol: the KSP's default
  /// relative tolerance (-<prefix>ksp_rtol overrides it).
  explicit PressureSolver(const Decomposition& dec, const std::string& prefix = "pressure_", double rtol = 1e-6);
  ~PressureSolver();
  PressureSolver(const PressureSolver&) = delete;
  PressureSolver& operator=(const PressureSolver&) = delete;

  /// Makes u divergence free in the liquid cells (phi < 0). phi: liquid
  /// signed distance at cell centres with halos filled; weights: open face
  /// fractions. q (cell field) holds the scaled pressure p*dt/rho: its old
  /// value is the initial guess (warm start), its new one is written with
  /// halos filled. On return faces adjacent to a liquid cell carry the
  /// projected velocity and closed faces the solid's; faces between two air
  /// cells keep their value (the caller extrapolates into them).
  /// u_solid (moving solids): the solid's velocity component on each face,
  /// the flux through a face's closed part (u . n = u_solid . n) and the
  /// velocity of closed faces; null for static solids.
  /// density: rho / rho0 on each face (Eq. 11 with the ghost mass); the
  /// operator becomes div (rho0 / rho) grad and the update u -= (rho0 /
  /// rho) grad q; null: the constant density.
  /// Throws core::SolverDiverged. Collective.
  /// separating: the liquid separates from the container walls where they
  /// would pull it (SeparatingWalls; the value u holds at such a face is
  /// its flux and stays there); null: every wall face holds u . n = 0.
  ProjectionStats project(MacField& u, const Field& phi, const FaceWeights& weights, Field& q,
                          const MacField* u_solid = nullptr, const MacField* density = nullptr,
                          const SeparatingWalls* separating = nullptr);

  /// Solves the same system for another right-hand side: A psi = dx^2 rhs
  /// over the liquid cells (A ~ -dx^2 div grad: psi = 0 at the free surface
  /// through the ghost fluid, no flux through solid faces). psi: the initial
  /// guess in, the solution out (air cells 0, halos filled). rhs is taken
  /// over and released once the system holds it, before the solve: its
  /// field is not alive at the solve's peak of memory. Throws
  /// core::SolverDiverged. Collective.
  ProjectionStats solve(Field rhs, const Field& phi, const FaceWeights& weights, Field& psi);
  /// out = -grad psi on every open face next to a liquid cell (ghost fluid
  /// at the free surface), 0 on every other face. Not collective.
  void gradient(const Field& psi, const Field& phi, const FaceWeights& weights, MacField& out) const;

  /// Discrete divergence (1/s) of u in each owned liquid cell, 0 elsewhere.
  /// Not collective.
  /// walls_from_u: the container walls' faces carry the flux u holds there
  /// (after a projection with a SeparatingWalls), else none.
  void divergence(const MacField& u, const Field& phi, const FaceWeights& weights, Field& div,
                  const MacField* u_solid = nullptr, bool walls_from_u = false) const;

 private:
  struct Native;  // the KSP and the multigrid DM (PETSc objects)
  struct System;  // one step's matrix, right-hand side and solution
  void setup_geometric_mg();
  /// b_i of an unknown cell (i, j, k).
  using Rhs = std::function<double(int, int, int)>;
  /// The fine operator's coefficient fields and roles for the matrix-free
  /// multigrid (-pressure_pc_type mfmg), and b, x as compact vectors.
  void build_matrix_free(System& sys, const Field& phi, const FaceWeights& w, const Field& q, const Rhs& rhs,
                         const MacField* density, const std::function<void()>& built);
  /// Numbers the rows, assembles A q = b, solves and writes q (air 0, halos
  /// filled). built: called once b is held (before the multigrid's levels
  /// are built), when rhs is no longer read.
  ProjectionStats solve_cells(const Field& phi, const FaceWeights& w, Field& q, const Rhs& rhs,
                              const MacField* density = nullptr, const std::function<void()>& built = nullptr);
  grid::BasicField<char> mark_unknowns(const Field& phi, const FaceWeights& w) const;
  void assemble(System& sys, const Field& phi, const FaceWeights& w, const Field& q, const Rhs& rhs,
                const MacField* density) const;
  void solve_system(System& sys, ProjectionStats& st);
  /// walls_from_u: the container walls' closed faces keep the value u holds
  /// (separate_walls), else the solid's.
  void apply_gradient(MacField& u, const Field& phi, const FaceWeights& w, const Field& q, const MacField* u_solid,
                      const MacField* density = nullptr, bool walls_from_u = false) const;
  /// SeparatingWalls: sets every closed container-wall face of the ghosted box
  /// to 0 but those that let their liquid go, which keep u; returns how
  /// many of those belong to owned cells.
  long long separate_walls(MacField& u, const Field& phi, const FaceWeights& w, const Field& q,
                           const SeparatingWalls& separating) const;

  const Decomposition& dec_;
  std::string prefix_;
  double rtol_ = 1e-6;
  double theta_min_ = 1e-2;
  bool full_box_ = false;     ///< every owned cell is a row (geometric multigrid)
  bool matrix_free_ = false;  ///< -pressure_pc_type mfmg: shell operator and V-cycle (multigrid.hpp)
  MultigridOptions mg_options_;
  Multigrid::CoarseGrids mg_grids_;  ///< the matrix-free multigrid's coarse decompositions, made at the first solve
  std::unique_ptr<Native> native_;
};

}  // namespace ghostflip::pressure
