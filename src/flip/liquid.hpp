#pragma once
// The liquid region for the pressure solve, and the paper's air-side
// interface distance |x_air - xbar| - r that places the free surface.
#include "decomposition/decomposition.hpp"
#include "src/flip/params.hpp"
#include "src/solids/solids.hpp"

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
/// 1.5 dx. Then a liquid cell at a bulk surface (liquid across from each
/// of its air faces and one cell beyond, no face cut by a solid in
/// `weights`, which may be null) whose centre has a positive distance is
/// air with that distance, so that the surface can lie below a cell centre.
/// Before that, air pockets inside the liquid (air cells beside it that no
/// path of such cells joins to air farther from it) are made liquid
/// (liquid.cpp, close_pockets).
/// The halo particles must cover max(dx, R, R_far) around the owned region; the
/// field halo must be 2 cells or more. Halos filled. Collective.
void liquid_distance(const Particles& own, const Particles& halo, const DistanceRadii& radii, const Decomposition& dec,
                     const solids::FaceWeights* weights, Field& phi);

}  // namespace ghostflip::flip
