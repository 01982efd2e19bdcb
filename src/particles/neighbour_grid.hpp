#pragma once
// Cell-sorted particle indices for fixed-radius neighbour queries.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>  // SIZE_MAX
#include <vector>

#include "src/core/vec3.hpp"

namespace ghostflip::particles {

using core::floor_int;
using core::Vec3;

/// Buckets points by cubes of side `cell` of a lattice anchored at the
/// origin (so bucket boundaries are the same on every rank). Positions are
/// copied in bucket order (one array per axis), so a query walks contiguous
/// memory. query(x, r, f) calls f(index, squared distance) for every point
/// within r of x, in an order that depends on the points given: sums that
/// must not depend on the decomposition are made order-free by their callers
/// (integer sums). Not collective.
class NeighbourGrid {
 public:
  NeighbourGrid(const std::vector<const Vec3*>& points, double cell) : h_(cell) {
    for (int a = 0; a < 3; ++a) sorted_[a].assign(points.size() + kPad, 0.0);
    if (points.empty()) return;
    // The extreme coordinates give the extreme buckets: x / h and the floor
    // are monotonic, so one division per axis instead of one per point.
    lower_ = upper_ = *points[0];
    for (const Vec3* p : points)
      for (int a = 0; a < 3; ++a) {
        lower_[a] = std::min(lower_[a], (*p)[a]);
        upper_[a] = std::max(upper_[a], (*p)[a]);
      }
    for (int a = 0; a < 3; ++a) {
      lo_[a] = floor_int(lower_[a] / h_);
      n_[a] = floor_int(upper_[a] / h_) - lo_[a] + 1;
    }
    start_.assign(static_cast<size_t>(n_[0]) * n_[1] * n_[2] + 1, 0);
    std::vector<unsigned> b(points.size());
    for (size_t i = 0; i < points.size(); ++i) {
      b[i] = static_cast<unsigned>(bucket(*points[i]));
      ++start_[b[i] + 1];
    }
    for (size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    order_.resize(points.size());
    {
      std::vector<unsigned> fill(start_.begin(), start_.end() - 1);
      for (size_t i = 0; i < points.size(); ++i) order_[fill[b[i]]++] = static_cast<unsigned>(i);
    }
    for (size_t s = 0; s < order_.size(); ++s)
      for (int a = 0; a < 3; ++a) sorted_[a][s] = (*points[order_[s]])[a];
  }

  template <class F>
  void query(const Vec3& x, double r, F&& f) const {
    const double r2 = r * r;
    runs_near(x, r, [&](unsigned s0, unsigned s1) {
      for (unsigned s = s0; s < s1; ++s) {
        const double dx = sorted_[0][s] - x.x, dy = sorted_[1][s] - x.y, dz = sorted_[2][s] - x.z;
        const double d2 = dx * dx + dy * dy + dz * dz;
        if (d2 <= r2) f(order_[s], d2);
      }
    });
  }
  /// Calls f(s0, s1) for the runs of slots (one per row of buckets along x)
  /// whose buckets meet the cube of half-width r around x: every point
  /// within r of x is in one of them.
  template <class F>
  void runs_near(const Vec3& x, double r, F&& f) const {
    if (order_.empty()) return;
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::max(0, floor_int((x[a] - r) / h_) - lo_[a]);
      hi[a] = std::min(n_[a] - 1, floor_int((x[a] + r) / h_) - lo_[a]);
    }
    for (int k = lo[2]; k <= hi[2]; ++k)
      for (int j = lo[1]; j <= hi[1]; ++j) {
        const size_t row = static_cast<size_t>(n_[0]) * (j + static_cast<size_t>(n_[1]) * k);
        const unsigned s0 = start_[row + lo[0]], s1 = start_[row + hi[0] + 1];  // a run of buckets along x
        if (s0 < s1) f(s0, s1);
      }
  }

  // Bucket-level access, for kernels that serve all points of a bucket from
  // one gathered neighbourhood (contiguous, branch-free inner loops).
  size_t buckets() const { return start_.empty() ? 0 : start_.size() - 1; }
  /// Number of points (slots).
  size_t size() const { return order_.size(); }
  /// Slots [begin(c), end(c)) of bucket c; slot s holds point index(s) at sorted(s).
  unsigned begin(size_t c) const { return start_[c]; }
  unsigned end(size_t c) const { return start_[c + 1]; }
  unsigned index(unsigned s) const { return order_[s]; }
  Vec3 sorted(unsigned s) const { return {sorted_[0][s], sorted_[1][s], sorted_[2][s]}; }
  /// Coordinate a (0, 1, 2) of all points in slot order (contiguous),
  /// followed by kPad zeros: a kernel may load whole SIMD vectors past a
  /// run's end and mask the lanes beyond it.
  const double* coordinate(int a) const { return sorted_[a].data(); }
  static constexpr unsigned kPad = 8;
  /// The smallest and largest coordinates of the points per axis (lower >
  /// upper when there are none: core::cells_spanning is then empty).
  const Vec3& lower() const { return lower_; }
  const Vec3& upper() const { return upper_; }
  /// The lattice as arrays (for a copy on a GPU, src/gpu/gpu.hpp): the
  /// bucket side, the first bucket's index and the buckets along axis a,
  /// the first slot of each bucket (buckets() + 1 values, x fastest) and the
  /// point index of each slot.
  double cell() const { return h_; }
  int origin(int a) const { return lo_[a]; }
  int extent(int a) const { return n_[a]; }
  const unsigned* starts() const { return start_.data(); }
  const unsigned* indices() const { return order_.data(); }
  /// The rows of buckets (dj, dk) and their half-width di along x whose cubes
  /// come within r of a bucket's cube; the same for every bucket, so it is
  /// made once per radius.
  struct Stencil {
    std::vector<std::array<int, 3>> rows;  ///< dj, dk, di
  };
  Stencil stencil(double r) const {
    Stencil st;
    const int R = static_cast<int>(std::ceil(r / h_));
    auto gap = [&](int d) { return std::max(0, std::abs(d) - 1) * h_; };  // cube-to-cube distance along an axis
    for (int dk = -R; dk <= R; ++dk)
      for (int dj = -R; dj <= R; ++dj) {
        const double rest = r * r - gap(dj) * gap(dj) - gap(dk) * gap(dk);
        if (rest >= 0) st.rows.push_back({dj, dk, std::min(R, static_cast<int>(std::sqrt(rest) / h_) + 1)});
      }
    return st;
  }
  /// Calls f(s0, s1) for runs of slots covering every point within the
  /// stencil's radius of any point of bucket c.
  template <class F>
  void near_bucket(size_t c, const Stencil& st, F&& f) const {
    const int a = static_cast<int>(c % n_[0]), b = static_cast<int>((c / n_[0]) % n_[1]),
              k = static_cast<int>(c / (static_cast<size_t>(n_[0]) * n_[1]));
    for (const auto& [dj, dk, di] : st.rows) {
      if (k + dk < 0 || k + dk >= n_[2] || b + dj < 0 || b + dj >= n_[1]) continue;
      const int lo = std::max(0, a - di), hi = std::min(n_[0] - 1, a + di);
      const size_t row = static_cast<size_t>(n_[0]) * ((b + dj) + static_cast<size_t>(n_[1]) * (k + dk));
      if (start_[row + lo] < start_[row + hi + 1]) f(start_[row + lo], start_[row + hi + 1]);
    }
  }

  /// True when some point for which counts(index) holds lies strictly closer
  /// than r to x. The bucket holding x is searched first, where such a point
  /// most likely is, and the search stops at the first.
  template <class P>
  bool any_closer(const Vec3& x, double r, P&& counts) const {
    if (order_.empty()) return false;
    const double r2 = r * r;
    auto scan = [&](unsigned s0, unsigned s1) {
      for (unsigned s = s0; s < s1; ++s) {
        const double dx = sorted_[0][s] - x.x, dy = sorted_[1][s] - x.y, dz = sorted_[2][s] - x.z;
        if (dx * dx + dy * dy + dz * dz < r2 && counts(order_[s])) return true;
      }
      return false;
    };
    int lo[3], hi[3], c[3];
    bool inside = true;
    for (int a = 0; a < 3; ++a) {
      c[a] = floor_int(x[a] / h_) - lo_[a];
      inside = inside && c[a] >= 0 && c[a] < n_[a];
      lo[a] = std::max(0, floor_int((x[a] - r) / h_) - lo_[a]);
      hi[a] = std::min(n_[a] - 1, floor_int((x[a] + r) / h_) - lo_[a]);
    }
    size_t home = SIZE_MAX;
    if (inside) {
      home = c[0] + static_cast<size_t>(n_[0]) * (c[1] + static_cast<size_t>(n_[1]) * c[2]);
      if (scan(start_[home], start_[home + 1])) return true;
    }
    for (int k = lo[2]; k <= hi[2]; ++k)
      for (int j = lo[1]; j <= hi[1]; ++j) {
        const size_t row = static_cast<size_t>(n_[0]) * (j + static_cast<size_t>(n_[1]) * k);
        for (int i = lo[0]; i <= hi[0]; ++i)
          if (row + i != home && scan(start_[row + i], start_[row + i + 1])) return true;
      }
    return false;
  }

 private:
  size_t bucket(const Vec3& p) const {
    int c[3];
    for (int a = 0; a < 3; ++a) c[a] = std::min(n_[a] - 1, std::max(0, floor_int(p[a] / h_) - lo_[a]));
    return c[0] + static_cast<size_t>(n_[0]) * (c[1] + static_cast<size_t>(n_[1]) * c[2]);
  }
  double h_;
  int lo_[3] = {0, 0, 0}, n_[3] = {0, 0, 0};
  Vec3 lower_{1e300, 1e300, 1e300}, upper_{-1e300, -1e300, -1e300};
  std::vector<unsigned> start_, order_;
  std::vector<double> sorted_[3];  // positions in slot order, one array per axis
};

}  // namespace ghostflip::particles
