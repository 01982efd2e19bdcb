#pragma once
// Cell-sorted particle indices for fixed-radius neighbour queries.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "src/core/vec3.hpp"

namespace ghostflip {

/// Buckets points by cubes of side `cell` of a lattice anchored at the
/// origin (so bucket boundaries are the same on every rank), with the points
/// of a bucket in the order of their keys (ids): a query visits points in an
/// order that does not depend on the decomposition, so sums over neighbours
/// are reproducible. Positions are copied in bucket order, so a query walks
/// contiguous memory. query(x, r, f) calls f(index, squared distance) for
/// every point within r of x. Not collective.
class NeighbourGrid {
 public:
  NeighbourGrid(const std::vector<const Vec3*>& points, double cell, const std::vector<std::int64_t>* keys = nullptr)
      : h_(cell) {
    if (points.empty()) return;
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      lo[a] = hi[a] = static_cast<int>(std::floor((*points[0])[a] / h_));
    }
    for (const Vec3* p : points)
      for (int a = 0; a < 3; ++a) {
        const int c = static_cast<int>(std::floor((*p)[a] / h_));
        lo[a] = std::min(lo[a], c);
        hi[a] = std::max(hi[a], c);
      }
    for (int a = 0; a < 3; ++a) {
      lo_[a] = lo[a];
      n_[a] = hi[a] - lo[a] + 1;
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
    if (keys)
      for (size_t c = 0; c + 1 < start_.size(); ++c)
        std::sort(order_.begin() + start_[c], order_.begin() + start_[c + 1],
                  [&](unsigned x, unsigned y) { return (*keys)[x] < (*keys)[y]; });
    sorted_.resize(points.size());
    for (size_t s = 0; s < order_.size(); ++s) sorted_[s] = *points[order_[s]];
  }

  template <class F>
  void query(const Vec3& x, double r, F&& f) const {
    if (sorted_.empty()) return;
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::max(0, static_cast<int>(std::floor((x[a] - r) / h_)) - lo_[a]);
      hi[a] = std::min(n_[a] - 1, static_cast<int>(std::floor((x[a] + r) / h_)) - lo_[a]);
    }
    const double r2 = r * r;
    for (int k = lo[2]; k <= hi[2]; ++k)
      for (int j = lo[1]; j <= hi[1]; ++j) {
        const size_t row = static_cast<size_t>(n_[0]) * (j + static_cast<size_t>(n_[1]) * k);
        const unsigned s0 = start_[row + lo[0]], s1 = start_[row + hi[0] + 1];  // a run of buckets along x
        for (unsigned s = s0; s < s1; ++s) {
          const double dx = sorted_[s].x - x.x, dy = sorted_[s].y - x.y, dz = sorted_[s].z - x.z;
          const double d2 = dx * dx + dy * dy + dz * dz;
          if (d2 <= r2) f(order_[s], d2);
        }
      }
  }

 private:
  size_t bucket(const Vec3& p) const {
    int c[3];
    for (int a = 0; a < 3; ++a)
      c[a] = std::min(n_[a] - 1, std::max(0, static_cast<int>(std::floor(p[a] / h_)) - lo_[a]));
    return c[0] + static_cast<size_t>(n_[0]) * (c[1] + static_cast<size_t>(n_[1]) * c[2]);
  }
  double h_;
  int lo_[3] = {0, 0, 0}, n_[3] = {0, 0, 0};
  std::vector<unsigned> start_, order_;
  std::vector<Vec3> sorted_;
};

}  // namespace ghostflip
