#pragma once
// The nodes of a grid `factor` times finer than the FLIP grid (the surface
// grid), laid over the ranks like the FLIP cells: a rank owns the fine nodes
// on the low side of its cells, the last rank along an axis also the closing
// node plane. One layer of ghost nodes lets each rank close its cells on the
// high side with its neighbour's values, so pieces computed per rank meet on
// bitwise-equal node values.
#include <memory>

#include "decomposition/decomposition.hpp"

namespace ghostflip::decomposition {

class NodeGrid {
 public:
  /// Collective. factor >= 1: fine cells per FLIP cell and axis.
  NodeGrid(const Decomposition& dec, int factor);
  ~NodeGrid();
  NodeGrid(const NodeGrid&) = delete;
  NodeGrid& operator=(const NodeGrid&) = delete;

  int factor() const { return factor_; }
  double spacing() const { return h_; }
  /// Fine cells per axis over the whole domain (nodes: one more).
  const Index3& cells() const { return cells_; }
  /// Node indices this rank owns / holds (owned plus one ghost layer, clipped).
  const Box3i& owned() const { return owned_; }
  const Box3i& ghosted() const { return ghosted_; }
  /// Fine cells whose eight nodes this rank holds and no lower rank claims:
  /// [owned.lo, owned.hi) clipped to the domain's cells. Their union over the
  /// ranks is every fine cell, once.
  Box3i cells_owned() const;
  /// A field over the held nodes (owned and ghost). Not collective.
  Field make_field(double value = 0) const { return Field(Stagger::Cell, ghosted_, owned_, value); }
  /// Owner to ghost. Collective.
  void fill_halo(Field& f) const;

 private:
  const Decomposition* dec_;  ///< whose neighbours exchange the ghost layer
  int factor_ = 1;
  double h_ = 0;
  Index3 cells_{0, 0, 0};
  Box3i owned_{}, ghosted_{};
};

}  // namespace ghostflip::decomposition
