#include "decomposition/decomposition.hpp"

#include <petscdmda.h>

#include <algorithm>
#include <stdexcept>
#include <string>

#include "decomposition/native.hpp"
#include "src/core/error.hpp"
#include "src/core/petsc.hpp"

namespace ghostflip::decomposition {

void Decomposition::check_indices(const GridGeometry& geometry) {
  const Index3& n = geometry.cells;
  // PETSc's indices: the face grids have (n + 1) n n points.
  const double points = double(n[0] + 1) * (n[1] + 1) * (n[2] + 1);
  if (sizeof(PetscInt) < 8 && points > 2147483647.0)
    throw core::InputError("key 'domain.cells': " + std::to_string(n[0]) + "x" + std::to_string(n[1]) + "x" +
                           std::to_string(n[2]) + " needs " + std::to_string(static_cast<long long>(points)) +
                           " grid indices, more than this PETSc's 32-bit indices hold (2^31 - 1); use at most "
                           "1289^3 cells or a PETSc built with --with-64-bit-indices");
}

Decomposition::Decomposition(const GridGeometry& geometry, int halo, Scope scope)
    : native_(std::make_unique<Native>()), halo_(halo), geometry_(geometry) {
  const MPI_Comm comm = native_->comm = scope == Scope::World ? PETSC_COMM_WORLD : PETSC_COMM_SELF;
  MPI_Comm_rank(comm, &rank_);
  MPI_Comm_size(comm, &size_);
  const Index3& n = geometry.cells;
  if (halo < 1) throw std::invalid_argument("halo width must be at least 1");
  check_indices(geometry);

  std::array<std::vector<int>, 3> cells;
  {
    // PETSc refuses a split whose pieces are thinner than the stencil, but
    // only on the ranks with such a piece, which then leave the others
    // waiting in DMSetUp. So its split is taken from a probe of width 1
    // (which fails, if at all, on every rank alike: more ranks than cells),
    // checked here against the halo on every rank. The decomposition keeps
    // no DMDA: its boxes follow from the split, and its halos are exchanged
    // by messages to the neighbours (exchange_layers).
    DM probe = nullptr;
    GF_PETSC(PetscPushErrorHandler(PetscReturnErrorHandler, nullptr));
    PetscErrorCode ierr =
        DMDACreate3d(comm, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DMDA_STENCIL_BOX, n[0], n[1], n[2],
                     PETSC_DECIDE, PETSC_DECIDE, PETSC_DECIDE, 1, 1, nullptr, nullptr, nullptr, &probe);
    if (!ierr) ierr = DMSetUp(probe);
    GF_PETSC(PetscPopErrorHandler());
    const std::string grid = std::to_string(n[0]) + "x" + std::to_string(n[1]) + "x" + std::to_string(n[2]);
    std::string per_axis;
    for (int a = 0; a < 3; ++a) per_axis += (a ? " x " : "") + std::to_string(std::max(1, n[a] / halo));
    const std::string advice = "; use fewer ranks or more cells (pieces of at least " + std::to_string(halo) +
                               " cells allow at most " + per_axis + " ranks along the axes)";
    if (ierr) {
      DMDestroy(&probe);
      throw core::InputError("decomposition: " + std::to_string(size_) + " ranks cannot split the " + grid + " grid" +
                             advice);
    }
    PetscInt pm, pn, pp;
    GF_PETSC(DMDAGetInfo(probe, nullptr, nullptr, nullptr, nullptr, &pm, &pn, &pp, nullptr, nullptr, nullptr, nullptr,
                         nullptr, nullptr));
    const PetscInt* pr[3];
    GF_PETSC(DMDAGetOwnershipRanges(probe, &pr[0], &pr[1], &pr[2]));
    const PetscInt procs[3] = {pm, pn, pp};
    std::array<std::vector<PetscInt>, 3> ranges;
    for (int a = 0; a < 3; ++a) {
      ranges[a].assign(pr[a], pr[a] + procs[a]);
      // Along an axis one rank spans there is no neighbour to exchange with
      // (the ghosted box stops at the walls), so any width will do.
      for (const PetscInt w : ranges[a])
        if (procs[a] > 1 && w < halo) {
          DMDestroy(&probe);
          throw core::InputError("decomposition: " + std::to_string(size_) + " ranks split the " + grid +
                                 " grid into pieces of " + std::to_string(w) + " cells along axis " +
                                 std::to_string(a) + ", fewer than the halo width " + std::to_string(halo) + advice);
        }
    }
    GF_PETSC(DMDestroy(&probe));
    for (int a = 0; a < 3; ++a) cells[a].assign(ranges[a].begin(), ranges[a].end());
  }
  build(cells);
}

Decomposition::Decomposition(const GridGeometry& geometry, int halo, const std::array<std::vector<int>, 3>& ranges)
    : native_(std::make_unique<Native>()), halo_(halo), geometry_(geometry) {
  native_->comm = PETSC_COMM_WORLD;
  MPI_Comm_rank(native_->comm, &rank_);
  MPI_Comm_size(native_->comm, &size_);
  if (halo < 1) throw std::invalid_argument("halo width must be at least 1");
  check_indices(geometry);
  // Every rank checks the same split, so all throw alike.
  long long procs = 1;
  for (int a = 0; a < 3; ++a) {
    procs *= static_cast<long long>(ranges[a].size());
    long long total = 0;
    for (const int w : ranges[a]) {
      total += w;
      if (w < 1 || (ranges[a].size() > 1 && w < halo))
        throw core::InputError("decomposition: a slab of " + std::to_string(w) + " cells along axis " +
                               std::to_string(a) + ", fewer than the halo width " + std::to_string(halo));
    }
    if (total != geometry.cells[a])
      throw core::InputError("decomposition: the slabs along axis " + std::to_string(a) + " hold " +
                             std::to_string(total) + " cells, the grid " + std::to_string(geometry.cells[a]));
  }
  if (procs != size_)
    throw core::InputError("decomposition: a process grid of " + std::to_string(procs) + " ranks for " +
                           std::to_string(size_));
  build(ranges);
}

Decomposition::Decomposition(Coarse, const Decomposition& parent, const GridGeometry& geometry, int halo,
                             const std::array<std::vector<int>, 3>& ranges)
    : native_(std::make_unique<Native>()), halo_(halo), geometry_(geometry) {
  native_->comm = parent.native_->comm;
  MPI_Comm_rank(native_->comm, &rank_);
  MPI_Comm_size(native_->comm, &size_);
  build(ranges);
}

std::unique_ptr<Decomposition> Decomposition::coarsened(int halo) const {
  // Every rank knows every slab (cell_starts_), so all ranks decide alike.
  std::array<std::vector<int>, 3> ranges;
  for (int a = 0; a < 3; ++a)
    for (int r = 0; r < procs_[a]; ++r) {
      const int w = cell_starts_[a][r + 1] - cell_starts_[a][r];
      if (w % 2 != 0 || (procs_[a] > 1 && w / 2 < halo) || w / 2 < 1) return nullptr;
      ranges[a].push_back(w / 2);
    }
  GridGeometry g = geometry_;
  for (int a = 0; a < 3; ++a) g.cells[a] /= 2;
  g.dx *= 2;
  return std::unique_ptr<Decomposition>(new Decomposition(Coarse{}, *this, g, halo, ranges));
}

void Decomposition::build(const std::array<std::vector<int>, 3>& ranges) {
  // -halo_overlap 0: every begin_* exchange completes at once, as the plain
  // exchanges do (the same results; the before/after of the overlap).
  overlap_ = core::option_bool(nullptr, "-halo_overlap", true);
  const Index3& n = geometry_.cells;
  for (int a = 0; a < 3; ++a) {
    procs_[a] = static_cast<int>(ranges[a].size());
    cell_starts_[a].assign(procs_[a] + 1, 0);
    for (int r = 0; r < procs_[a]; ++r) cell_starts_[a][r + 1] = cell_starts_[a][r] + ranges[a][r];
    if (cell_starts_[a].back() != n[a]) throw std::logic_error("decomposition: ownership ranges do not cover the grid");
  }
  if (procs_[0] * procs_[1] * procs_[2] != size_)
    throw std::logic_error("decomposition: the process grid does not match the ranks");
  // Ranks are numbered with x fastest, as a DMDA numbers them (the pressure
  // solver's PCMG mode builds one with these ranges).
  my_coord_ = {rank_ % procs_[0], (rank_ / procs_[0]) % procs_[1], rank_ / (procs_[0] * procs_[1])};
  // Cells: this rank's slab per axis. Faces of axis a: those on the low side
  // of the owned cells, the last rank along a also owning the closing face.
  // Ghosts: `halo` layers around, clipped to the domain (no periodicity).
  for (int s = 0; s < 4; ++s) {
    const Box3i own = owned_by(rank_, Stagger(s));
    Box3i ghost;
    for (int a = 0; a < 3; ++a) {
      const int points = n[a] + (s == a + 1 ? 1 : 0);
      ghost.lo[a] = std::max(0, own.lo[a] - halo_);
      ghost.hi[a] = std::min(points, own.hi[a] + halo_);
    }
    owned_[s] = own;
    ghosted_[s] = ghost;
  }
  for (int dk = -1; dk <= 1; ++dk)
    for (int dj = -1; dj <= 1; ++dj)
      for (int di = -1; di <= 1; ++di) {
        if (di == 0 && dj == 0 && dk == 0) continue;
        Index3 c{my_coord_[0] + di, my_coord_[1] + dj, my_coord_[2] + dk};
        bool inside = true;
        for (int a = 0; a < 3; ++a) inside = inside && c[a] >= 0 && c[a] < procs_[a];
        if (!inside) continue;
        neighbours_.push_back(c[0] + procs_[0] * (c[1] + procs_[1] * c[2]));
        neighbour_dirs_.push_back({di, dj, dk});
      }
}

Decomposition::~Decomposition() = default;

int Decomposition::owner_of_cell(const Index3& c) const {
  Index3 pc;
  for (int a = 0; a < 3; ++a) {
    const auto& st = cell_starts_[a];
    // The slab r holds cells [st[r], st[r+1]).
    pc[a] = static_cast<int>(std::upper_bound(st.begin() + 1, st.end() - 1, c[a]) - (st.begin() + 1));
  }
  return pc[0] + procs_[0] * (pc[1] + procs_[1] * pc[2]);
}

Box3i Decomposition::owned_by(int r, Stagger s) const {
  const Index3 pc{r % procs_[0], (r / procs_[0]) % procs_[1], r / (procs_[0] * procs_[1])};
  const int face = static_cast<int>(s) - 1;  // the axis of a face stagger, else -1
  Box3i b;
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = cell_starts_[a][pc[a]];
    b.hi[a] = cell_starts_[a][pc[a] + 1] + (face == a && pc[a] == procs_[a] - 1 ? 1 : 0);
  }
  return b;
}

std::pair<Vec3, Vec3> Decomposition::owned_region(int r) const {
  Index3 pc{r % procs_[0], (r / procs_[0]) % procs_[1], r / (procs_[0] * procs_[1])};
  Vec3 lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = cell_starts_[a][pc[a]] * geometry_.dx;
    hi[a] = cell_starts_[a][pc[a] + 1] * geometry_.dx;
  }
  return {lo, hi};
}

// The whole halo by messages to the neighbours (owned layers to their
// ghosts, or ghosts added into their owners), rather than the DMDA's
// scatters: those copy the whole array twice per exchange and hold index
// maps, scatters and a local and a global vector per stagger, about 60 bytes
// per box cell on each rank.
void Decomposition::fill_halo(Field& f) const {
  exchange_layers(f, halo_, false);
}

void Decomposition::sum_halo(Field& f) const {
  exchange_layers(f, halo_, true);
  exchange_layers(f, halo_, false);
}

}  // namespace ghostflip::decomposition
