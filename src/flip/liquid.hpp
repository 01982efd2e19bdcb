#pragma once
// The liquid region for the pressure solve, and the paper's air-side
// interface distance min(|x - x_air| - r) that places the free surface.
#include "decomposition/decomposition.hpp"

namespace ghostflip::flip {

using decomposition::Decomposition;
using grid::Field;
using particles::Particles;

/// The liquid region and the air-side interface distance, per owned cell:
/// a cell holding a particle is liquid (phi = -dx/2); an air cell gets the
/// paper's d = min_x (|x - x_air| - r) over the particles of the six
/// cells across its faces, clamped to [0, 1.5 dx] (section 4). The halo particles
/// must cover one cell around the owned region. Halos filled. Collective.
void liquid_distance(const Particles& own, const Particles& halo, double radius, const Decomposition& dec, Field& phi);

}  // namespace ghostflip::flip
