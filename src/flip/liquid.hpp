#pragma once
// The liquid region for the pressure solve, and the paper's air-side
// interface distance |x_air - xbar| - r that places the free surface.
#include "decomposition/decomposition.hpp"
#include "src/flip/params.hpp"

namespace ghostflip::flip {

using decomposition::Decomposition;
using grid::Field;
using particles::Particles;

/// The liquid region and the air-side interface distance, per owned cell:
/// a cell holding a particle is liquid (phi = -dx/2); an air cell with a
/// liquid cell across a face gets d = |x_air - xbar| - r, xbar the mean of
/// the particles within kernel_radius R weighted by (1 - |x - x_air|^2/R^2)^3,
/// clamped to [0, 1.5 dx]; where no particle lies within R, the paper's
/// min_x |x - x_air| - r_nearest over the particles of the six cells across
/// its faces (section 4; docs/sheets.md, "Deviations"); other air cells
/// 1.5 dx. The
/// halo particles must cover max(dx, R) around the owned region. Halos
/// filled. Collective.
void liquid_distance(const Particles& own, const Particles& halo, const DistanceRadii& radii, const Decomposition& dec,
                     Field& phi);

}  // namespace ghostflip::flip
