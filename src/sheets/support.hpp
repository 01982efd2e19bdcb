#pragma once
// The liquid that solids and walls stand for in the sheet stage's sums: a
// film lying on a wall is the surface of a liquid that the wall supports,
// not a sheet that must be kept from breaking. Near a solid, the sums
// (Eq. 1-3, 11) gain the moments of particles at the seeded spacing d0 and
// mass m0 filling the solid side of its local planes, integrated as a
// continuum over W_smooth's ball: in closed form for one plane, by a table
// of the quarter-space for two perpendicular planes, and by quadrature of the
// remaining overlaps for any other arrangement (docs/sheets.md, "Walls").
#include <vector>

#include "src/core/vec3.hpp"
#include "src/sheets/moments.hpp"

namespace ghostflip::sheets {

/// A plane of a solid near a particle: distance d >= 0 from the particle,
/// unit normal n out of the solid (the solid is where (y - x) . n < -d).
struct Plane {
  double d = 0;
  core::Vec3 n;
};

/// Adds to mo (offsets relative to the particle) the moments of the liquid
/// filling the union of the planes' solid half-spaces within radius h.
/// Not collective.
void add_support(Moments& mo, const std::vector<Plane>& planes, double h, double d0, double m0);

/// The same by brute-force quadrature on a grid of n^3 cubes over the ball
/// (each point in or out by the union, no ramp): for tests.
Moments support_by_quadrature(const std::vector<Plane>& planes, double h, double d0, double m0, int n);

}  // namespace ghostflip::sheets
