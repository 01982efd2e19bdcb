#include "decomposition/node_grid.hpp"

#include <algorithm>
#include <stdexcept>

namespace ghostflip::decomposition {

NodeGrid::NodeGrid(const Decomposition& dec, int factor) : dec_(&dec), factor_(factor) {
  if (factor < 1) throw std::invalid_argument("node grid factor must be at least 1");
  const GridGeometry& g = dec.geometry();
  h_ = g.dx / factor;
  const Index3& P = dec.process_grid();
  const Index3& my = dec.process_coord();
  for (int a = 0; a < 3; ++a) {
    cells_[a] = g.cells[a] * factor;
    const auto& st = dec.cell_starts(a);
    owned_.lo[a] = st[my[a]] * factor;
    owned_.hi[a] = st[my[a] + 1] * factor + (my[a] == P[a] - 1 ? 1 : 0);  // the closing node plane
  }
  // One ghost layer on the sides where a neighbour is, clipped at the walls.
  for (int a = 0; a < 3; ++a) {
    ghosted_.lo[a] = std::max(0, owned_.lo[a] - 1);
    ghosted_.hi[a] = std::min(cells_[a] + 1, owned_.hi[a] + 1);
  }
}

NodeGrid::~NodeGrid() = default;

Box3i NodeGrid::cells_owned() const {
  Box3i b = owned_;
  for (int a = 0; a < 3; ++a) b.hi[a] = std::min(b.hi[a], cells_[a]);
  return b;
}

void NodeGrid::fill_halo(Field& f) const {
  dec_->fill_halo(f, 1);
}

}  // namespace ghostflip::decomposition
