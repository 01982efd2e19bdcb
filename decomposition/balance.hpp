#pragma once
// Load balancing: the split of the cells over the ranks chosen from where
// the work is (particles, liquid cells and the box), rather than PETSc's even
// split of the box. The split stays a tensor product of slabs (the halo
// exchange, the multigrid's coarse levels and PCMG need one); the process
// grid and the slab boundaries are chosen from a histogram of the work over
// blocks of cells, the same on every rank.
#include <array>
#include <string>
#include <vector>

#include "decomposition/decomposition.hpp"

namespace ghostflip::decomposition {

/// PETSc options -balance (on by default), -balance_threshold,
/// -balance_cell_weight, -balance_box_weight.
struct BalanceOptions {
  bool enabled = true;
  /// A new split is looked for when the particles' or the liquid cells'
  /// max / mean over the ranks passes this (checked at start and after
  /// every frame).
  double threshold = 1.10;
  /// The work of a liquid cell and of a box cell, in particles. Measured on
  /// the reference dam break (docs/scaling.md, "Load balancing"): the
  /// pressure solve per liquid cell against the particle phases per
  /// particle, and the passes over the whole box per box cell.
  double cell_weight = 3.0;
  double box_weight = 0.15;
  /// From the PETSc options database. Throws core::InputError for values
  /// out of range (threshold < 1, negative weights). Not collective.
  static BalanceOptions from_options();
};

/// This rank's work: its particles and its liquid cells (owned cells with
/// phi < 0: the pressure unknowns but for the extension into solids).
struct Load {
  long long particles = 0, liquid_cells = 0;
};
Load load_of(const Particles& p, const Field& phi);

/// max / mean over the ranks of each figure (1 where the mean is 0).
struct Imbalance {
  double particles = 1, liquid_cells = 1;
  double worst() const { return particles > liquid_cells ? particles : liquid_cells; }
};
/// Collective.
Imbalance imbalance(const Decomposition& dec, const Load& mine);

/// A split of the grid (cells per slab along each axis) and the imbalance
/// the histogram predicts for it.
struct Split {
  std::array<std::vector<int>, 3> ranges;
  Imbalance predicted;
  /// "2x2x1 (x 24+24, y 12+36, z 48)".
  std::string describe() const;
};

/// Edge of the histogram's blocks in cells, and the granularity of the
/// slab boundaries: 2^k, k the halvings of the grid (while every extent
/// stays even) until the grid has at most 32^3 cells, where the pressure
/// multigrid gathers its coarsest level. Boundaries on multiples of it keep
/// every rank's extents even down to that level, so a balanced split costs
/// the multigrid no level.
int balance_block(const GridGeometry& g);

/// The split of dec's grid over dec's ranks that minimises the largest
/// rank's work (particles + cell_weight liquid cells + box_weight box
/// cells), over every process grid the halo allows; among those within 1%
/// of the best, the one with the smallest cut area (halo traffic). Slabs
/// along an axis several ranks share are at least dec.halo() cells thick.
/// Collective (one sum of the histogram); every rank gets the same split.
Split balanced_split(const Decomposition& dec, const Particles& p, const Field& phi, const BalanceOptions& o);

}  // namespace ghostflip::decomposition
