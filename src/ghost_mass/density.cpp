#include "src/ghost_mass/density.hpp"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <stdexcept>

#include "src/core/simd.hpp"

namespace ghostflip::ghost_mass {

using particles::NeighbourGrid;

namespace {
// Four lanes (GCC vector extensions: AVX2 on the x86-64-v3 and v4 clones,
// two SSE2 halves on the baseline). A run's length is arbitrary, so whole
// vectors are loaded past its end (the grid pads its coordinates) and the
// lanes beyond it are masked: a vectorised loop's scalar remainder cost more
// than the sums on runs of a few points.
constexpr unsigned kLanes = 4;
typedef double Vd __attribute__((vector_size(8 * kLanes)));
typedef std::int64_t Vi __attribute__((vector_size(8 * kLanes)));
static_assert(kLanes <= NeighbourGrid::kPad, "a vector loaded at a run's last point stays inside the padding");

// Unaligned loads and bit casts by memcpy, through references: a function
// returning a vector would change the ABI between the clones.
template <class V, class T>
inline void load(V& v, const T* p) {
  std::memcpy(&v, p, sizeof v);
}
template <class To, class From>
inline void bit_cast(To& to, const From& from) {
  static_assert(sizeof(To) == sizeof(From));
  std::memcpy(&to, &from, sizeof to);
}
}  // namespace

GF_CLONES double ghost_densities(const NeighbourGrid& grid, size_t own, double radius, std::vector<double>& rho) {
  const double inv_r2 = 1 / (radius * radius);
  const double *X = grid.coordinate(0), *Y = grid.coordinate(1), *Z = grid.coordinate(2);
  const unsigned n = static_cast<unsigned>(grid.size());
  const Vd one = Vd{} + 1, scale = Vd{} + inv_r2, half_unit = Vd{} + 0x1p49, round = Vd{} + 0x1p52;
  const Vi two52 = Vi{} + 0x4330000000000000;  // the bits of 2^52
  const Vi magnitude = Vi{} + 0x7fffffffffffffff;
  Vi lane;
  for (unsigned l = 0; l < kLanes; ++l) lane[l] = l;
  // Each pair once, from its lower slot, into both sums (see density.hpp);
  // halo slots take part, as a pair of an owned and a halo point may be met
  // from the halo side. The sums are integers: the same whichever side adds.
  std::vector<std::int64_t> total(n + kLanes, 0);
  std::int64_t* const out = total.data();
  const int extent[3] = {grid.extent(0), grid.extent(1), grid.extent(2)};
  // Slot s against the runs of buckets [lo, hi] (rows along x).
  auto sum_point = [&](unsigned s, const int* lo, const int* hi) {
    const Vd xa = Vd{} + X[s], ya = Vd{} + Y[s], za = Vd{} + Z[s];
    Vi acc = {};
    for (int k = lo[2]; k <= hi[2]; ++k)
      for (int j = lo[1]; j <= hi[1]; ++j) {
        const size_t row = static_cast<size_t>(extent[0]) * (j + static_cast<size_t>(extent[1]) * k);
        const unsigned s1 = grid.begin(row + static_cast<size_t>(hi[0]) + 1);
        const Vi end = Vi{} + static_cast<std::int64_t>(s1);
        for (unsigned b = std::max(grid.begin(row + static_cast<size_t>(lo[0])), s + 1); b < s1; b += kLanes) {
          Vd x, y, z;
          load(x, X + b);
          load(y, Y + b);
          load(z, Z + b);
          const Vd dx = xa - x, dy = ya - y, dz = za - z;
          const Vd w = one - (dx * dx + dy * dy + dz * dz) * scale;
          Vi w_bits;
          bit_cast(w_bits, w);
          Vd abs_w;
          bit_cast(abs_w, w_bits & magnitude);
          // max(0, w) 2^50 = (w + |w|) 2^49 (exact: doubling and halving
          // are), rounded to an integer by adding 2^52 and read off the bits.
          const Vd v = (w + abs_w) * half_unit + round;
          Vi v_bits;
          bit_cast(v_bits, v);
          const Vi term = (v_bits - two52) & (lane + static_cast<std::int64_t>(b) < end);
          acc += term;
          Vi sum;
          load(sum, out + b);
          sum += term;
          std::memcpy(out + b, &sum, sizeof sum);
        }
      }
    std::int64_t own_sum = std::int64_t{1} << 50;  // the point's own term: w = 1
    for (unsigned l = 0; l < kLanes; ++l) own_sum += acc[l];
    total[s] += own_sum;
  };
  // Bucket by bucket, in slot order (the buckets' order). The buckets are
  // two radii wide, so a point's reach along an axis is its own bucket and
  // the neighbour on the side of the bucket's middle that it lies on: two
  // comparisons per axis, where NeighbourGrid::runs_near takes the floors of
  // (x -+ r) / h (six divisions per point: a third of this function's time
  // went to finding the runs). The margin, 1e-9 of a bucket and far above
  // the rounding of the corners and of the grid's own x / h, can add a
  // neighbour bucket but never drop one: a superset of the pairs within
  // reach, whose extra terms are 0, so the sums keep their bits.
  const double h = grid.cell(), margin = 1e-9 * h;
  if (n > 0 && !(h >= 2 * radius))
    throw std::logic_error("ghost_densities: the grid's buckets must be at least two radii wide");
  const double* const p[3] = {X, Y, Z};
  size_t c = 0;
  for (int k = 0; k < extent[2]; ++k)
    for (int j = 0; j < extent[1]; ++j)
      for (int i = 0; i < extent[0]; ++i, ++c) {
        const int at[3] = {i, j, k};
        double low[3], high[3];  // a point below low reaches the bucket below, one above high the bucket above
        for (int a = 0; a < 3; ++a) {
          const double corner = (grid.origin(a) + at[a]) * h;
          low[a] = corner + margin;
          high[a] = corner + h - margin;
        }
        for (unsigned s = grid.begin(c); s < grid.end(c); ++s) {
          int lo[3], hi[3];
          for (int a = 0; a < 3; ++a) {
            lo[a] = std::max(0, at[a] - static_cast<int>(p[a][s] - radius < low[a]));
            hi[a] = std::min(extent[a] - 1, at[a] + static_cast<int>(p[a][s] + radius >= high[a]));
          }
          sum_point(s, lo, hi);
        }
      }
  double rho_max = 0;
  for (unsigned s = 0; s < n; ++s) {
    const unsigned i = grid.index(s);
    if (i >= own) continue;  // halo copies: their own ranks sum them
    rho[i] = static_cast<double>(total[s]) * 0x1p-50;
    rho_max = std::max(rho_max, rho[i]);
  }
  return rho_max;
}

}  // namespace ghostflip::ghost_mass
