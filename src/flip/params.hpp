#pragma once
// The FLIP core's parameters: the [flip] table (transfer, seeding and the
// free-surface distance).
#include "src/config/config.hpp"
#include "src/transfer/transfer.hpp"

namespace ghostflip::flip {

struct FlipParams {
  double flip_ratio = 0.95;   ///< FLIP/PIC blend of G2P over ratio_time
  double ratio_time = 0.006;  ///< s; a substep dt blends with flip_ratio^(dt / ratio_time)
  transfer::Kernel kernel = transfer::Kernel::Trilinear;
  double sharp_radius = 1.0;     ///< alpha5: W_sharp (Eq. 12) and ghost density (Eq. 15) radius, units of d0
  double sharp_clamp = 0.1;      ///< W_sharp is evaluated at |r| >= sharp_clamp * h
  int particles_per_axis = 2;    ///< seeding per cell and axis (2 -> 8 per cell)
  double jitter = 0.1;           ///< seed jitter, fraction of the particle spacing d0
  long long seed = 1;            ///< seed of the jitter
  double particle_radius = 1.0;  ///< r of the free-surface distance, units of d0
};

/// Reads [flip] (absent: the defaults). Throws core::InputError.
FlipParams parse_flip(const config::Table& root);

}  // namespace ghostflip::flip
