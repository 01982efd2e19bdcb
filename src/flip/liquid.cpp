#include "src/flip/liquid.hpp"

#include <algorithm>
#include <cmath>

namespace ghostflip::flip {

using core::Box3i;
using core::floor_int;
using core::Vec3;
using grid::for_each;
using grid::Stagger;

void liquid_distance(const Particles& own, const Particles& halo, const DistanceRadii& radii, const Decomposition& dec,
                     Field& phi) {
  const double dx = dec.geometry().dx, R = radii.R;
  const core::Index3& cells = dec.geometry().cells;
  const Vec3 size = dec.geometry().size();
  const Box3i owned = dec.owned(Stagger::Cell);
  // The cells within R of an air cell's centre: `ring` cells around it.
  const int ring = std::max(1, static_cast<int>(std::ceil(R / dx - 0.5)));
  // Cells of the owned box grown by the ring, bucketed by a counting sort.
  Box3i box = owned;
  for (int a = 0; a < 3; ++a) {
    box.lo[a] -= ring;
    box.hi[a] += ring;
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
    // Only an air cell with a liquid cell across a face bounds the liquid.
    static constexpr int nb[6][3] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
    bool beside_liquid = false;
    for (const auto& o : nb) {
      const long long b = bucket(i + o[0], j + o[1], k + o[2]);
      beside_liquid = beside_liquid || start[b + 1] > start[b];
    }
    if (!beside_liquid) return;
    // Air cell: |x_air - xbar| - r, xbar the mean of the particles within R
    // weighted by k(s) = (1 - s^2)^3 (Zhu & Bridson 2005; the surface stage's
    // level set, docs/surface.md). The paper's min_x |x - x_air| - r over the
    // particles of the six cells across its faces follows the single highest
    // particle: each jittered column got its own theta, and a still tank
    // moved at 3.5e-2 m/s. The mean follows a particle layer.
    // A container wall mirrors the liquid (the lattice goes on into it, as
    // in the surface stage): without the images the mean next to a wall
    // leans away from it and the surface sinks there.
    const Vec3 c{(i + 0.5) * dx, (j + 0.5) * dx, (k + 0.5) * dx};
    double sw = 0;
    Vec3 sx{};
    for (int kk = k - ring; kk <= k + ring; ++kk)
      for (int jj = j - ring; jj <= j + ring; ++jj)
        for (int ii = i - ring; ii <= i + ring; ++ii) {
          int src[3] = {ii, jj, kk}, flip[3] = {0, 0, 0};  // flip: -1 about 0, +1 about L
          for (int a = 0; a < 3; ++a) {
            if (src[a] < 0) {
              src[a] = -src[a] - 1;
              flip[a] = -1;
            } else if (src[a] >= cells[a]) {
              src[a] = 2 * cells[a] - 1 - src[a];
              flip[a] = 1;
            }
          }
          const long long b = bucket(src[0], src[1], src[2]);
          for (int s = start[b]; s < start[b + 1]; ++s) {
            Vec3 x = position(sorted[s]);
            for (int a = 0; a < 3; ++a)
              if (flip[a]) x[a] = (flip[a] < 0 ? 0.0 : 2 * size[a]) - x[a];
            const Vec3 d = x - c;
            const double s2 = dot(d, d) / (R * R);
            if (s2 >= 1) continue;
            const double w = (1 - s2) * (1 - s2) * (1 - s2);
            sw += w;
            sx += w * d;
          }
        }
    if (sw > 0) {
      phi(i, j, k) = std::clamp(core::norm((1 / sw) * sx) - radii.r, 0.0, 1.5 * dx);
      return;
    }
    // No particle within R (the liquid cell across the face holds its
    // particles only on its far side: a surface close to its centre): the
    // nearest particle of the six cells across the faces.
    double best2 = 1e300;
    for (const auto& o : nb) {
      const long long b = bucket(i + o[0], j + o[1], k + o[2]);
      for (int s = start[b]; s < start[b + 1]; ++s) {
        const Vec3 d = position(sorted[s]) - c;
        best2 = std::min(best2, dot(d, d));
      }
    }
    phi(i, j, k) = std::clamp(std::sqrt(best2) - radii.r_nearest, 0.0, 1.5 * dx);
  });
  dec.fill_halo(phi);
}

}  // namespace ghostflip::flip
