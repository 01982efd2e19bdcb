#include "decomposition/node_grid.hpp"

#include <petscdmda.h>

#include <stdexcept>

#include "decomposition/native.hpp"
#include "src/core/petsc.hpp"

namespace ghostflip::decomposition {

struct NodeGrid::Native {
  core::OwnedDM dm;
};

NodeGrid::NodeGrid(const Decomposition& dec, int factor) : factor_(factor), native_(std::make_unique<Native>()) {
  if (factor < 1) throw std::invalid_argument("node grid factor must be at least 1");
  const GridGeometry& g = dec.geometry();
  h_ = g.dx / factor;
  const Index3& P = dec.process_grid();
  std::array<std::vector<PetscInt>, 3> lr;
  const Index3& my = dec.process_coord();
  for (int a = 0; a < 3; ++a) {
    cells_[a] = g.cells[a] * factor;
    const auto& st = dec.cell_starts(a);
    for (int r = 0; r < P[a]; ++r) lr[a].push_back(static_cast<PetscInt>(st[r + 1] - st[r]) * factor);
    lr[a].back() += 1;  // the closing node plane
    owned_.lo[a] = st[my[a]] * factor;
    owned_.hi[a] = st[my[a] + 1] * factor + (my[a] == P[a] - 1 ? 1 : 0);
  }
  if (dec.size() == 1) {
    ghosted_ = owned_;
    return;
  }
  GF_PETSC(DMDACreate3d(comm(dec), DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DMDA_STENCIL_BOX,
                        cells_[0] + 1, cells_[1] + 1, cells_[2] + 1, P[0], P[1], P[2], 1, 1, lr[0].data(), lr[1].data(),
                        lr[2].data(), native_->dm.out()));
  GF_PETSC(DMSetUp(native_->dm));
  PetscInt xs, ys, zs, xm, ym, zm;
  GF_PETSC(DMDAGetCorners(native_->dm, &xs, &ys, &zs, &xm, &ym, &zm));
  const Box3i check{{int(xs), int(ys), int(zs)}, {int(xs + xm), int(ys + ym), int(zs + zm)}};
  for (int a = 0; a < 3; ++a)
    if (check.lo[a] != owned_.lo[a] || check.hi[a] != owned_.hi[a])
      throw std::logic_error("node grid: DMDA ownership differs from the cell decomposition");
  GF_PETSC(DMDAGetGhostCorners(native_->dm, &xs, &ys, &zs, &xm, &ym, &zm));
  ghosted_ = Box3i{{int(xs), int(ys), int(zs)}, {int(xs + xm), int(ys + ym), int(zs + zm)}};
}

NodeGrid::~NodeGrid() = default;

Box3i NodeGrid::cells_owned() const {
  Box3i b = owned_;
  for (int a = 0; a < 3; ++a) b.hi[a] = std::min(b.hi[a], cells_[a]);
  return b;
}

void NodeGrid::fill_halo(Field& f) const {
  if (native_->dm) decomposition::fill_halo(native_->dm, f.data());  // one rank: no ghosts
}

}  // namespace ghostflip::decomposition
