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
  auto& dms = native_->dm;
  const Index3& n = geometry.cells;
  if (halo < 1) throw std::invalid_argument("halo width must be at least 1");
  check_indices(geometry);

  DM cell = nullptr;
  {
    // PETSc refuses a split whose pieces are thinner than the stencil, but
    // only on the ranks with such a piece, which then leave the others
    // waiting in DMSetUp. So its split is taken from a probe of width 1
    // (which fails, if at all, on every rank alike: more ranks than cells),
    // checked here against the halo on every rank, and then built.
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
    GF_PETSC(DMDACreate3d(comm, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DMDA_STENCIL_BOX, n[0], n[1],
                          n[2], pm, pn, pp, 1, halo, ranges[0].data(), ranges[1].data(), ranges[2].data(), &cell));
    GF_PETSC(DMSetUp(cell));
  }
  dms[0] = cell;
  build_from_cell_dm();
}

Decomposition::Decomposition(Coarse, const Decomposition& parent, const GridGeometry& geometry, int halo,
                             const std::array<std::vector<int>, 3>& ranges)
    : native_(std::make_unique<Native>()), halo_(halo), geometry_(geometry) {
  const MPI_Comm comm = native_->comm = parent.native_->comm;
  MPI_Comm_rank(comm, &rank_);
  MPI_Comm_size(comm, &size_);
  const Index3& n = geometry.cells;
  std::array<std::vector<PetscInt>, 3> r;
  for (int a = 0; a < 3; ++a) r[a].assign(ranges[a].begin(), ranges[a].end());
  DM cell = nullptr;
  GF_PETSC(DMDACreate3d(comm, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DMDA_STENCIL_BOX, n[0], n[1], n[2],
                        static_cast<PetscInt>(r[0].size()), static_cast<PetscInt>(r[1].size()),
                        static_cast<PetscInt>(r[2].size()), 1, halo, r[0].data(), r[1].data(), r[2].data(), &cell));
  GF_PETSC(DMSetUp(cell));
  native_->dm[0] = cell;
  build_from_cell_dm();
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

void Decomposition::build_from_cell_dm() {
  auto& dms = native_->dm;
  DM cell = dms[0];
  const Index3& n = geometry_.cells;
  const int halo = halo_;
  const MPI_Comm comm = native_->comm;
  PetscInt m, nn, p;
  GF_PETSC(DMDAGetInfo(cell, nullptr, nullptr, nullptr, nullptr, &m, &nn, &p, nullptr, nullptr, nullptr, nullptr,
                       nullptr, nullptr));
  procs_ = {static_cast<int>(m), static_cast<int>(nn), static_cast<int>(p)};
  const PetscInt* ranges[3];
  GF_PETSC(DMDAGetOwnershipRanges(cell, &ranges[0], &ranges[1], &ranges[2]));
  std::array<std::vector<PetscInt>, 3> lr;
  for (int a = 0; a < 3; ++a) {
    cell_starts_[a].assign(procs_[a] + 1, 0);
    lr[a].assign(ranges[a], ranges[a] + procs_[a]);
    for (int r = 0; r < procs_[a]; ++r) {
      // (The probe above refused pieces thinner than the halo.)
      cell_starts_[a][r + 1] = cell_starts_[a][r] + static_cast<int>(lr[a][r]);
    }
  }
  // On one rank there is no halo to exchange (the ghosted box is the owned
  // box), and a DMDA's index maps and scatters cost about 15 bytes per grid
  // point each: keep only the cell DM there and compute the boxes directly.
  for (int a = 0; a < 3; ++a) {
    if (size_ == 1) continue;
    std::array<std::vector<PetscInt>, 3> fr = lr;
    fr[a].back() += 1;  // the last rank along a owns the closing face
    PetscInt M[3] = {n[0], n[1], n[2]};
    M[a] += 1;
    DM face = nullptr;
    GF_PETSC(DMDACreate3d(comm, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DMDA_STENCIL_BOX, M[0], M[1],
                          M[2], m, nn, p, 1, halo, fr[0].data(), fr[1].data(), fr[2].data(), &face));
    GF_PETSC(DMSetUp(face));
    dms[a + 1] = face;
  }
  for (int s = 0; s < 4; ++s) {
    if (!dms[s]) {  // one rank: owned = ghosted = the whole face grid
      Index3 hi = n;
      hi[s - 1] += 1;
      owned_[s] = ghosted_[s] = Box3i{{0, 0, 0}, hi};
      continue;
    }
    PetscInt xs, ys, zs, xm, ym, zm;
    GF_PETSC(DMDAGetCorners(dms[s], &xs, &ys, &zs, &xm, &ym, &zm));
    owned_[s] = Box3i{{int(xs), int(ys), int(zs)}, {int(xs + xm), int(ys + ym), int(zs + zm)}};
    GF_PETSC(DMDAGetGhostCorners(dms[s], &xs, &ys, &zs, &xm, &ym, &zm));
    ghosted_[s] = Box3i{{int(xs), int(ys), int(zs)}, {int(xs + xm), int(ys + ym), int(zs + zm)}};
  }
  // DMDA numbers ranks with x fastest.
  my_coord_ = {rank_ % procs_[0], (rank_ / procs_[0]) % procs_[1], rank_ / (procs_[0] * procs_[1])};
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

Decomposition::~Decomposition() {
  for (DM& d : native_->dm)
    if (d) DMDestroy(&d);
}

int Decomposition::owner_of_cell(const Index3& c) const {
  Index3 pc;
  for (int a = 0; a < 3; ++a) {
    const auto& st = cell_starts_[a];
    // The slab r holds cells [st[r], st[r+1]).
    pc[a] = static_cast<int>(std::upper_bound(st.begin() + 1, st.end() - 1, c[a]) - (st.begin() + 1));
  }
  return pc[0] + procs_[0] * (pc[1] + procs_[1] * pc[2]);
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

namespace {
struct PlacedLocal {
  DM dm;
  Vec local = nullptr, global = nullptr;
  PlacedLocal(DM d, double* data) : dm(d) {
    GF_PETSC(DMGetLocalVector(dm, &local));
    GF_PETSC(DMGetGlobalVector(dm, &global));
    GF_PETSC(VecPlaceArray(local, data));
  }
  ~PlacedLocal() {
    VecResetArray(local);
    DMRestoreLocalVector(dm, &local);
    DMRestoreGlobalVector(dm, &global);
  }
};
}  // namespace

void fill_halo(DM d, double* local) {
  PlacedLocal v(d, local);
  GF_PETSC(DMLocalToGlobal(d, v.local, INSERT_VALUES, v.global));
  GF_PETSC(DMGlobalToLocal(d, v.global, INSERT_VALUES, v.local));
}

void Decomposition::fill_halo(Field& f) const {
  if (size_ == 1) return;  // one rank: the ghosted box is the owned box (no periodicity)
  decomposition::fill_halo(dm(*this, f.stagger()), f.data());
}

void Decomposition::sum_halo(Field& f) const {
  if (size_ == 1) return;
  DM d = dm(*this, f.stagger());
  PlacedLocal v(d, f.data());
  GF_PETSC(VecZeroEntries(v.global));
  GF_PETSC(DMLocalToGlobal(d, v.local, ADD_VALUES, v.global));
  GF_PETSC(DMGlobalToLocal(d, v.global, INSERT_VALUES, v.local));
}

}  // namespace ghostflip::decomposition
