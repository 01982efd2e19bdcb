#include "src/grid/liquid.hpp"

#include <algorithm>
#include <cmath>

namespace ghostflip {

void liquid_distance(const Particles& own, const Particles& halo, double radius, const Decomposition& dec,
                     Field& phi) {
  const double dx = dec.geometry().dx;
  const Box3i owned = dec.owned(Stagger::Cell);
  // Cells of the owned box grown by one, bucketed by a counting sort.
  Box3i box = owned;
  for (int a = 0; a < 3; ++a) {
    box.lo[a] -= 1;
    box.hi[a] += 1;
  }
  const int nx = box.extent(0), ny = box.extent(1);
  auto bucket_of = [&](const Vec3& x) -> long long {
    int c[3];
    for (int a = 0; a < 3; ++a) {
      c[a] = static_cast<int>(std::floor(x[a] / dx));
      if (c[a] < box.lo[a] || c[a] >= box.hi[a]) return -1;
    }
    return (c[0] - box.lo[0]) + static_cast<long long>(nx) * ((c[1] - box.lo[1]) + static_cast<long long>(ny) * (c[2] - box.lo[2]));
  };
  std::vector<int> start(static_cast<size_t>(box.volume()) + 1, 0);
  const size_t total = own.size() + halo.size();
  std::vector<long long> cell(total);
  for (size_t n = 0; n < total; ++n) {
    const Vec3& x = n < own.size() ? own.position[n] : halo.position[n - own.size()];
    cell[n] = bucket_of(x);
    if (cell[n] >= 0) ++start[cell[n] + 1];
  }
  for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  std::vector<Vec3> sorted(static_cast<size_t>(start.back()));
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (size_t n = 0; n < total; ++n)
      if (cell[n] >= 0) sorted[fill[cell[n]]++] = n < own.size() ? own.position[n] : halo.position[n - own.size()];
  }
  phi.fill(1.5 * dx);
  for_each(owned, [&](int i, int j, int k) {
    auto bucket = [&](int ii, int jj, int kk) {
      return (ii - box.lo[0]) + static_cast<long long>(nx) * ((jj - box.lo[1]) + static_cast<long long>(ny) * (kk - box.lo[2]));
    };
    const long long self = bucket(i, j, k);
    if (start[self + 1] > start[self]) {  // a cell holding a particle is liquid
      phi(i, j, k) = -0.5 * dx;
      return;
    }
    // Air cell: the paper's distance min_x (|x - x_air| - r) over the particles
    // of the liquid cells across its six faces.
    const Vec3 c{(i + 0.5) * dx, (j + 0.5) * dx, (k + 0.5) * dx};
    double best2 = 1e300;
    static constexpr int nb[6][3] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
    for (const auto& o : nb) {
      const long long b = bucket(i + o[0], j + o[1], k + o[2]);
      for (int s = start[b]; s < start[b + 1]; ++s) {
        const Vec3 d = sorted[s] - c;
        best2 = std::min(best2, dot(d, d));
      }
    }
    phi(i, j, k) = std::clamp(std::sqrt(best2) - radius, 0.0, 1.5 * dx);
  });
  dec.fill_halo(phi);
}

}  // namespace ghostflip
