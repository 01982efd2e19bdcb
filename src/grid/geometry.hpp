#pragma once
// The uniform grid of the whole domain.
#include "src/core/vec3.hpp"

namespace ghostflip::grid {

using core::Box3i;
using core::Index3;
using core::Vec3;

/// Uniform grid geometry: cubic cells of size dx, the domain [0, cells*dx).
struct GridGeometry {
  Index3 cells{0, 0, 0};
  double dx = 0;
  Vec3 size() const { return {cells[0] * dx, cells[1] * dx, cells[2] * dx}; }
};

}  // namespace ghostflip::grid
