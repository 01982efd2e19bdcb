#include "src/ghost_mass/density.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "src/core/simd.hpp"

namespace ghostflip::ghost_mass {

using particles::NeighbourGrid;

GF_CLONES double ghost_densities(const NeighbourGrid& grid, size_t own, double radius, std::vector<double>& rho) {
  const double inv_r2 = 1 / (radius * radius);
  constexpr std::int64_t two52 = 0x4330000000000000;  // the bits of 2^52
  const double *X = grid.coordinate(0), *Y = grid.coordinate(1), *Z = grid.coordinate(2);
  double rho_max = 0;
  for (unsigned s = 0; s < grid.size(); ++s) {
    const unsigned i = grid.index(s);
    if (i >= own) continue;  // halo copies: their own ranks sum them
    const double xa = X[s], ya = Y[s], za = Z[s];
    std::int64_t total = 0;
    grid.runs_near(grid.sorted(s), radius, [&](unsigned s0, unsigned s1) {
      for (unsigned k = s0; k < s1; ++k) {
        const double dx = xa - X[k], dy = ya - Y[k], dz = za - Z[k];
        const double w = 1 - (dx * dx + dy * dy + dz * dz) * inv_r2;
        const double v = (w + std::abs(w)) * 0x1p49 + 0x1p52;  // max(0, w) 2^50, exactly
        std::int64_t bits;
        std::memcpy(&bits, &v, sizeof bits);
        total += bits - two52;
      }
    });
    rho[i] = static_cast<double>(total) * 0x1p-50;
    rho_max = std::max(rho_max, rho[i]);
  }
  return rho_max;
}

}  // namespace ghostflip::ghost_mass
