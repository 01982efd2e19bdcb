#pragma once
// The liquid region for the pressure solve, and the paper's air-side
// interface distance |x_air - xbar| - r that places the free surface.
#include "decomposition/decomposition.hpp"

namespace ghostflip::flip {

using decomposition::Decomposition;
using grid::Field;
using particles::Particles;

/// The liquid region and the air-side interface distance, per owned cell:
/// a cell holding a particle is liquid (phi = -dx/2); an air cell with a
/// liquid cell across a face gets d = |x_air - xbar| - r, xbar the mean of
/// the particles within kernel_radius R weighted by (1 - |x - x_air|^2/R^2)^3,
/// clamped to [0, 1.5 dx]; other air cells 1.5 dx. The paper (section 4)
/// takes the nearest particle instead: docs/sheets.md, "Deviations". The
/// halo particles must cover max(dx, R) around the owned region. Halos
/// filled. Collective.
void liquid_distance(const Particles& own, const Particles& halo, double radius, double kernel_radius,
                     const Decomposition& dec, Field& phi);

}  // namespace ghostflip::flip
