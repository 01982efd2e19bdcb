#pragma once
// Eq. 15, the ghost density of every owned particle, on one rank's points
// (owned and halo copies) with no ranks, MPI or PETSc: the ghost-mass stage
// calls it, and the GPU kernel (src/gpu/) is checked against it by a program
// that runs where neither is installed.
#include <cstddef>
#include <vector>

#include "src/particles/neighbour_grid.hpp"

namespace ghostflip::ghost_mass {

/// Eq. 15 at every owned point of the grid (index below `own`), into rho
/// (by index); returns the largest.
///
/// The grid's buckets are two radii wide, so the cube around a particle
/// meets 2 buckets per axis: the 4 runs of 2 buckets (rows along x) that
/// hold its reach, about 64 points at the seeded spacing (one gathered
/// neighbourhood of 27 buckets per bucket took 216 per particle and 4x the
/// time; buckets of one radius, 27 points in 9 runs, took as long as these
/// and 8x the buckets' memory). The term is symmetric (the same squares from
/// either end), so each pair is evaluated once, from its lower slot, and
/// added to both sums: half the terms, the same bits (1.4x faster with the
/// masked four-lane loop; buckets sorted by x to trim the runs were slower,
/// buckets of one radius along x 1.08x faster but not cubes,
/// docs/ghost-mass.md).
///
/// Each term is W_smooth in fixed point (multiples of 2^-50), 0 at and
/// beyond the radius; the integer sum does not depend on the order. With
/// w = 1 - r^2/h^2, the term max(0, w) 2^50 = (w + |w|) 2^49 (exact:
/// doubling and halving are), in [0, 2^50], is rounded to an integer by
/// adding 2^52, where the doubles are the integers, and read off the bits:
/// no conversion instruction and no branch (written with max or min, the
/// compiler branched on w > 0, which most points fail at random, and the
/// mispredictions cost more than the sums).
double ghost_densities(const particles::NeighbourGrid& grid, size_t own, double radius, std::vector<double>& rho);

}  // namespace ghostflip::ghost_mass
