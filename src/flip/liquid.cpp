#include "src/flip/liquid.hpp"

#include <algorithm>
#include <cmath>

namespace ghostflip::flip {

using core::Box3i;
using core::floor_int;
using core::Vec3;
using grid::for_each;
using grid::Stagger;

void liquid_distance(const Particles& own, const Particles& halo, double radius, const Decomposition& dec, Field& phi) {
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
      c[a] = floor_int(x[a] / dx);
      if (c[a] < box.lo[a] || c[a] >= box.hi[a]) return -1;
    }
    return (c[0] - box.lo[0]) +
           static_cast<long long>(nx) * ((c[1] - box.lo[1]) + static_cast<long long>(ny) * (c[2] - box.lo[2]));
  };
  // Counting sort of particle indices (4 bytes each: this runs at the
  // memory peak of a step) by bucket.
  std::vector<int> start(static_cast<size_t>(box.volume()) + 1, 0);
  const size_t total = own.size() + halo.size();
  auto position = [&](size_t n) -> const Vec3& {
    return n < own.size() ? own.position[n] : halo.position[n - own.size()];
  };
  for (size_t n = 0; n < total; ++n) {
    const long long b = bucket_of(position(n));
    if (b >= 0) ++start[b + 1];
  }
  for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  std::vector<unsigned> sorted(static_cast<size_t>(start.back()));
  // Fill by advancing each bucket's start, then shift the starts back: no
  // second offset array and no stored bucket per particle.
  for (size_t n = 0; n < total; ++n) {
    const long long b = bucket_of(position(n));
    if (b >= 0) sorted[start[b]++] = static_cast<unsigned>(n);
  }
  for (size_t c = start.size() - 1; c > 0; --c) start[c] = start[c - 1];
  start[0] = 0;
  phi.fill(1.5 * dx);
  for_each(owned, [&](int i, int j, int k) {
    auto bucket = [&](int ii, int jj, int kk) {
      return (ii - box.lo[0]) +
             static_cast<long long>(nx) * ((jj - box.lo[1]) + static_cast<long long>(ny) * (kk - box.lo[2]));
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
        const Vec3 d = position(sorted[s]) - c;
        best2 = std::min(best2, dot(d, d));
      }
    }
    phi(i, j, k) = std::clamp(std::sqrt(best2) - radius, 0.0, 1.5 * dx);
  });
  dec.fill_halo(phi);
}

}  // namespace ghostflip::flip
