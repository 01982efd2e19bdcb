#pragma once
// Everything that knows about ranks: the grid layout over processes, halo
// exchange of grid fields, particle migration, halo particles and global
// reductions. Physics modules in src/ call these and never MPI directly. This
// header holds no MPI or PETSc type: the communicator is reached through
// decomposition/native.hpp by the few modules that pass it to PETSc or HDF5
// (pressure/, io/).
#include <algorithm>
#include <array>
#include <memory>
#include <utility>
#include <vector>

#include "src/core/vec3.hpp"
#include "src/grid/field.hpp"
#include "src/grid/geometry.hpp"
#include "src/grid/mac.hpp"
#include "src/particles/particles.hpp"

namespace ghostflip::decomposition {

using core::Box3i;
using core::Index3;
using core::Vec3;
using grid::Field;
using grid::GridGeometry;
using grid::MacField;
using grid::Stagger;
using particles::Particles;

/// What this process sent through its decompositions since it started: the
/// messages to neighbours and their bytes (field halos, particle migration,
/// halo particles), the all-to-all bytes (rebalancing, a restart on another
/// rank count: counted as one message per rank with data), and the
/// reductions. The KSP's own reductions (PETSc's, in the pressure solve's
/// dot products) are not counted.
struct Traffic {
  long long messages = 0, bytes = 0, reductions = 0;
  /// Exchanges with every neighbour (a message to each: field halos, and
  /// two for particles: count and payload), and with the face neighbours
  /// only (fill_faces): what the communication model scales to other
  /// process grids (docs/scaling.md).
  long long rounds = 0, face_rounds = 0;
};
/// Not collective.
Traffic traffic();

/// A halo exchange in flight (Decomposition::begin_fill_halo,
/// begin_fill_faces): the owned layers are packed and the messages posted,
/// the ghosts not yet written. Until finish(), work may read and write the
/// field's owned values (the messages carry copies) but must not read the
/// ghosts being filled: the overlap of communication with interior work.
/// finish() waits for the messages and writes the ghosts; the destructor
/// finishes an exchange left unfinished. The field must outlive it. Several
/// exchanges may be in flight at once; their messages are matched in the
/// order the exchanges began, so every rank begins them in the same order
/// (as every collective code path does). Collective, like the begin that
/// made it.
class HaloExchange {
 public:
  HaloExchange();
  HaloExchange(HaloExchange&&) noexcept;
  HaloExchange& operator=(HaloExchange&&) noexcept;
  ~HaloExchange();
  /// Does nothing when already finished (or when there was nothing to send).
  void finish();
  /// Lets MPI move the messages along without waiting (MPI_Testall): a
  /// large message between processes on one node is copied by the receiver
  /// inside an MPI call, so work that never calls MPI would leave it where
  /// it was until finish(). Kernels call it every so often between begin
  /// and finish. Not collective.
  void progress();

 private:
  friend class Decomposition;
  struct State;  // buffers and requests: decomposition/migration.cpp
  std::unique_ptr<State> state_;
};

/// Decomposition of a MAC grid over the ranks of a communicator.
///
/// The cells are split into a tensor-product process grid of slabs (PETSc's
/// DMDA split, taken once from a probe); every field carries halo() ghost
/// layers, clipped at the walls. The face grids of each axis share the cells'
/// ownership ranges, the last rank along an axis also owning the closing
/// face. So a rank owns exactly the faces on the low side of its owned cells
/// (plus the domain's last face), and cell ownership decides particle
/// ownership. Construction is collective.
class Decomposition {
 public:
  /// Which processes share the grid: all of them, or this one alone (a
  /// serial reference computed inside a parallel run, as tests do).
  enum class Scope { World, Self };
  /// Collective over the scope's processes. halo: ghost layers (cells) of
  /// every field; it must cover the widest stencil in use (interpolation +
  /// one CFL step of advection). Throws core::InputError when a rank would
  /// own fewer than `halo` cells along an axis that several ranks share.
  Decomposition(const GridGeometry& geometry, int halo, Scope scope = Scope::World);
  /// The same with a given split (load balancing, decomposition/balance.hpp):
  /// ranges[a][r] cells for the r-th slab along axis a; their counts give
  /// the process grid, whose product must be the ranks. Throws
  /// core::InputError for a split that does not cover the grid or has a
  /// slab thinner than `halo` along an axis several ranks share. Collective
  /// over all processes (every rank must pass the same split).
  Decomposition(const GridGeometry& geometry, int halo, const std::array<std::vector<int>, 3>& ranges);
  /// Throws core::InputError when the grid needs more indices than this
  /// PETSc's PetscInt holds (32-bit: (n + 1)^3 > 2^31 - 1). Not collective.
  static void check_indices(const GridGeometry& geometry);
  /// The same box with half the cells along every axis (cells of 2 dx),
  /// each rank owning the coarse cells over its own fine ones, with `halo`
  /// ghost layers: a level of the pressure solver's multigrid. Null when a
  /// rank's extent along some axis is odd, or when a coarse piece along an
  /// axis several ranks share would be thinner than `halo` (the same answer
  /// on every rank). Not collective.
  std::unique_ptr<Decomposition> coarsened(int halo) const;
  ~Decomposition();
  Decomposition(const Decomposition&) = delete;
  Decomposition& operator=(const Decomposition&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }
  int halo() const { return halo_; }
  const GridGeometry& geometry() const { return geometry_; }
  /// Process grid (ranks per axis), and this rank's place in it.
  const Index3& process_grid() const { return procs_; }
  const Index3& process_coord() const { return my_coord_; }

  /// Indices this rank owns / holds (owned + ghost, clipped to the domain).
  Box3i owned(Stagger s) const { return owned_[static_cast<int>(s)]; }
  Box3i ghosted(Stagger s) const { return ghosted_[static_cast<int>(s)]; }
  /// A field over this rank's ghosted box. Not collective.
  template <class T = double>
  grid::BasicField<T> make_field(Stagger s, T value = T{}) const {
    return grid::BasicField<T>(s, ghosted(s), owned(s), value);
  }
  /// The three face fields of a MAC velocity over the ghosted boxes.
  MacField make_mac(double value = 0) const {
    return MacField{{make_field(grid::face_stagger(0), value), make_field(grid::face_stagger(1), value),
                     make_field(grid::face_stagger(2), value)}};
  }

  /// Cell containing x (clamped into the domain). Inline: it runs per
  /// particle and per candidate pair.
  Index3 cell_of(const Vec3& x) const {
    Index3 c;
    for (int a = 0; a < 3; ++a) c[a] = std::clamp(core::floor_int(x[a] / geometry_.dx), 0, geometry_.cells[a] - 1);
    return c;
  }
  /// Rank owning a cell.
  int owner_of_cell(const Index3& c) const;
  /// Whether this rank owns the cell holding x (the cell_of that point).
  bool owns(const Vec3& x) const {
    const Index3 c = cell_of(x);
    return owned_[static_cast<int>(Stagger::Cell)].contains(c[0], c[1], c[2]);
  }
  /// Indices another rank owns.
  Box3i owned_by(int rank, Stagger s) const;
  /// Physical box [lo, hi) of a rank's owned cells.
  std::pair<Vec3, Vec3> owned_region(int rank) const;
  /// Start of each rank's slab of cells along an axis, then the cell count
  /// (procs_[axis] + 1 entries).
  const std::vector<int>& cell_starts(int axis) const { return cell_starts_[axis]; }
  /// The split: cells per slab along each axis (what the constructor with
  /// ranges takes).
  std::array<std::vector<int>, 3> ranges() const {
    std::array<std::vector<int>, 3> r;
    for (int a = 0; a < 3; ++a)
      for (int q = 0; q < procs_[a]; ++q) r[a].push_back(cell_starts_[a][q + 1] - cell_starts_[a][q]);
    return r;
  }
  /// Ranks adjacent to this one in the process grid (up to 26; not self).
  const std::vector<int>& neighbours() const { return neighbours_; }

  /// Owner to ghost (insert): ghost values become the owners' values. Collective.
  void fill_halo(Field& f) const;
  /// Ghost to owner (add): each owned value gains the deposits other ranks made
  /// into their ghost copy of it, then ghosts are refreshed. Collective.
  void sum_halo(Field& f) const;
  /// The same for the first `width` ghost layers only (width <= halo(), or
  /// of a field laid over the ranks like this decomposition's cells, such as
  /// NodeGrid's, whose ghost layers it must hold), for kernels with a narrow
  /// stencil that exchange often (the pressure multigrid's sweeps).
  /// sum_halo(f, width) adds the ghost layers into their owners and leaves
  /// the ghosts as they were. Collective.
  void fill_halo(Field& f, int width) const;
  void sum_halo(Field& f, int width) const;
  /// fill_halo(f, width) across the faces of the owned box only, from the
  /// up to 6 face neighbours: the ghosts at its edges and corners keep
  /// their values. For 7-point stencils, which read no other ghost (the
  /// multigrid's smoother). Collective.
  void fill_faces(Field& f, int width) const;
  /// fill_halo(f, width), fill_faces(f, width) and sum_halo(f, width) in
  /// two parts: the begin sends, HaloExchange::finish receives (see there
  /// for what may run in between; a sum's finish adds into the owned
  /// layers, after whatever was deposited there meanwhile). With the option
  /// -halo_overlap 0 they complete before returning. Collective.
  HaloExchange begin_fill_halo(Field& f, int width) const;
  HaloExchange begin_fill_faces(Field& f, int width) const;
  HaloExchange begin_sum_halo(Field& f, int width) const;

  /// Moves every particle to the rank owning its cell. Assumes a particle moved
  /// at most one subdomain since the last migration (CFL <= halo keeps it in a
  /// neighbour); a particle that skipped past the neighbours is an error.
  /// Returns early when nothing moves anywhere. Collective.
  void migrate(Particles& p) const;

  /// Moves every particle to the rank owning its cell, however far (all to
  /// all): for particles read in blocks that ignore the decomposition, as a
  /// restart on another rank count reads them. Keeps the order of the
  /// particles a rank receives from each source, sources in rank order.
  /// Collective.
  void redistribute(Particles& p) const;

  /// The same as redistribute for particles that mostly stay: only those
  /// that change owner are packed and sent (all to all), those that stay
  /// keep their order and come first, the arrivals follow in source order.
  /// For a new split of the same grid (load balancing). Collective.
  void migrate_far(Particles& p) const;

  /// Values of a field laid over `from` (another split of the same grid, on
  /// the same processes) into `to`, laid over this one: each owned value
  /// goes to its new owner (all to all), then the halo is filled.
  /// Collective.
  void remap(const Decomposition& from, const Field& f, Field& to) const;

  /// Copies (position, velocity, mass, id and every attribute) of the
  /// particles of other ranks within `radius` of this rank's owned region.
  /// Collective.
  Particles gather_halo_particles(const Particles& p, double radius) const;

  /// Global reductions (collective). Callers that need it compensate their
  /// local double sums first (CompensatedSum); the reduction adds one value
  /// per rank.
  double sum(double v) const;
  double max(double v) const;
  double min(double v) const;
  long long sum(long long v) const;
  long long max(long long v) const;
  /// Exclusive prefix sum over ranks (rank 0 gets 0).
  long long exscan(long long v) const;
  /// Element-wise global sum of a small array.
  void sum(double* v, int n) const;
  /// Element-wise global sum of integers.
  void sum(long long* v, int n) const;
  /// Rank 0's value on every rank (for a decision only rank 0 can make, such
  /// as whether its file operation succeeded). Collective.
  int broadcast(int v) const;
  /// Every rank's bytes, concatenated in rank order, on every rank. Collective;
  /// for small lists that a stage must process identically everywhere.
  std::vector<char> allgather(const std::vector<char>& mine) const;
  /// The same where every rank knows every rank's byte count (counts[r]),
  /// without the exchange of the counts: one collective instead of two, for
  /// a gather repeated with fixed sizes (the multigrid's replica).
  std::vector<char> allgather(const std::vector<char>& mine, const std::vector<int>& counts) const;
  /// Every rank's bytes, concatenated in rank order, on rank 0 (empty on the
  /// others), in messages of at most 1 GiB, so that a frame's particles
  /// gathered for a one-file format (the OpenVDB output) may pass MPI's int
  /// counts. Collective; not counted in traffic() (output, not the substep).
  std::vector<char> gather_to_root(const std::vector<char>& mine) const;
  void barrier() const;

 private:
  struct Coarse {};  // tag of the coarsened() constructor
  /// A grid split with the given cells per rank along each axis (ranges),
  /// over the communicator of `parent`. Not collective.
  Decomposition(Coarse, const Decomposition& parent, const GridGeometry& geometry, int halo,
                const std::array<std::vector<int>, 3>& ranges);
  /// Everything derived from the cells per rank along each axis: process
  /// grid, boxes and neighbours. Not collective.
  void build(const std::array<std::vector<int>, 3>& ranges);
  /// Sends, for each neighbour slot, a byte buffer and receives theirs.
  void exchange(const std::vector<std::vector<char>>& send, std::vector<std::vector<char>>& recv) const;

  struct Native;  // communicator and DMs: decomposition/native.hpp
  std::unique_ptr<Native> native_;
  friend const Native& native(const Decomposition& d);
  int rank_ = 0, size_ = 1, halo_ = 1;
  bool overlap_ = true;  ///< -halo_overlap: whether begin_* returns before the messages arrive
  GridGeometry geometry_;
  Index3 procs_{1, 1, 1};
  Index3 my_coord_{0, 0, 0};
  std::array<std::vector<int>, 3> cell_starts_;  ///< per axis, start of each process slab, plus end
  std::array<Box3i, 4> owned_{}, ghosted_{};
  std::vector<int> neighbours_;
  std::vector<Index3> neighbour_dirs_;  ///< process-grid offset of each neighbour
  void exchange_layers(Field& f, int width, bool add, bool faces_only = false) const;
  HaloExchange begin_layers(Field& f, int width, bool add, bool faces_only) const;
  /// redistribute (every particle sent, its own rank in rank order) and
  /// migrate_far (movers_only: the others stay in place, first).
  void send_to_owners(Particles& p, bool movers_only) const;
};

}  // namespace ghostflip::decomposition
