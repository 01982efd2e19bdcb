#pragma once
// The FLIP core's parameters: the [flip] table (transfer, seeding and the
// free-surface distance).
#include <algorithm>
#include <cmath>

#include "src/config/config.hpp"
#include "src/transfer/transfer.hpp"

namespace ghostflip::flip {

struct FlipParams {
  double flip_ratio = 0.95;   ///< FLIP/PIC blend of G2P over ratio_time
  double ratio_time = 0.006;  ///< s; a substep dt blends with flip_ratio^(dt / ratio_time)
  transfer::Kernel kernel = transfer::Kernel::Trilinear;
  double sharp_radius = 1.0;   ///< alpha5: W_sharp (Eq. 12) and ghost density (Eq. 15) radius, units of d0
  double sharp_clamp = 0.1;    ///< W_sharp is evaluated at |r| >= sharp_clamp * h
  int particles_per_axis = 2;  ///< seeding per cell and axis (2 -> 8 per cell)
  double jitter = 0.1;         ///< seed jitter, fraction of the particle spacing d0
  long long seed = 1;          ///< seed of the jitter
  double particle_radius = 0;  ///< r of the free-surface distance, units of d0; 0: calibrated_radius
  double distance_radius = 0;  ///< R of the free-surface distance's averaging, units of d0; 0: distance_kernel_radius
};

/// R (units of d0) of the free-surface distance: distance_radius, or when it
/// is 0, half a cell and one particle spacing (n/2 + 1 for n particles per
/// axis), so that an air cell's centre reaches the top particle layer of the
/// liquid cell below, and at least 2 (n = 1: the top particles lie a whole
/// spacing below).
inline double distance_kernel_radius(const FlipParams& p) {
  return p.distance_radius > 0 ? p.distance_radius : std::max(2.0, 0.5 * p.particles_per_axis + 1);
}

/// The r (units of d0) that puts the free surface of a seeded lattice,
/// n = particles_per_axis per cell and axis, on the face of its top cells
/// (liquid_distance's averaged distance, kernel radius R in units of d0):
/// the air cell above has its centre dx/2 over the face and the weighted
/// mean xbar of the lattice particles within R of it; r is |x_air - xbar|
/// less dx/2, so that the air cell's distance is dx/2 and theta = 1/2.
/// n = 2, R = 2: 0.5 d0. (The paper's nearest-particle distance with r = d0
/// put the surface 0.17 dx high.)
double calibrated_radius(int n, double R, double height);
inline double calibrated_radius(int n, double R) {
  return calibrated_radius(n, R, n / 2.0);
}
/// The same for the nearest particle alone (the fallback where no particle
/// lies within R): the air cell's centre lies dx/2 over the face, its
/// nearest particle dx/(2n) under it and, for even n, dx/(2n) aside along
/// both horizontal axes. n = 2: 0.658 d0.
inline double nearest_radius(int n) {
  const double v = 0.5 + 0.5 / n, h = n % 2 == 0 ? 0.5 / n : 0.0;
  return (std::sqrt(v * v + 2 * h * h) - 0.5) * n;
}
/// r in units of d0 of the nearest-particle fallback: particle_radius, or
/// the calibrated one when it is 0.
inline double nearest_liquid_radius(const FlipParams& p) {
  return p.particle_radius > 0 ? p.particle_radius : nearest_radius(p.particles_per_axis);
}
/// r in units of d0: particle_radius, or the calibrated one when it is 0.
inline double liquid_radius(const FlipParams& p) {
  return p.particle_radius > 0 ? p.particle_radius : calibrated_radius(p.particles_per_axis, distance_kernel_radius(p));
}

/// The kernel radius (units of d0) of the averaged distance at an air cell
/// with no particle within R: its liquid neighbour's top particles lie up
/// to 1.5 dx - d0/2 below its centre, and this reaches n/2 + 1/4 past R
/// (for n = 2, 1.625 dx). Within it the kernel mostly sees the top layer, so
/// the distance to the layer less the calibrated r (about d0/2) is the
/// surface's within 0.002 dx over the range on a seeded lattice, where the
/// nearest particle read it up to 0.03 dx high (a surface dropping into a
/// cell below; the first sloshing mode's trough; docs/accuracy.md).
inline double far_kernel_radius(const FlipParams& p) {
  return distance_kernel_radius(p) + 0.5 * p.particles_per_axis + 0.25;
}

/// The radii (m) of the free-surface distance (liquid_distance).
struct DistanceRadii {
  double r = 0;          ///< r of the averaged distance
  double R = 0;          ///< its kernel radius
  double r_far = 0;      ///< r of the averaged distance where no particle lies within R
  double R_far = 0;      ///< its kernel radius
  double r_nearest = 0;  ///< r of the nearest-particle fallback (none within R_far)
};
inline DistanceRadii distance_radii(const FlipParams& p, double d0) {
  const int n = p.particles_per_axis;
  // r_far calibrated with the air cell's centre a cell above the surface,
  // the middle of the range it serves.
  return {liquid_radius(p) * d0, distance_kernel_radius(p) * d0, calibrated_radius(n, far_kernel_radius(p), n) * d0,
          far_kernel_radius(p) * d0, nearest_liquid_radius(p) * d0};
}

/// Reads [flip] (absent: the defaults). Throws core::InputError.
FlipParams parse_flip(const config::Table& root);

}  // namespace ghostflip::flip
