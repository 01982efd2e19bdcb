#pragma once
// Cell-sorted particle indices for fixed-radius neighbour queries.
#include <cmath>
#include <vector>

#include "src/core/vec3.hpp"

namespace ghostflip {

/// Buckets points by cubes of side `cell` over their bounding box (counting
/// sort); query(x, r, f) calls f(index, squared distance) for every point
/// within r of x. Cost O(points) to build; a query visits the buckets that
/// the ball touches. Not collective.
class NeighbourGrid {
 public:
  NeighbourGrid(const std::vector<const Vec3*>& points, double cell) : pts_(points), h_(cell) {
    if (pts_.empty()) return;
    lo_ = *pts_[0];
    Vec3 hi = lo_;
    for (const Vec3* p : pts_)
      for (int a = 0; a < 3; ++a) {
        lo_[a] = std::min(lo_[a], (*p)[a]);
        hi[a] = std::max(hi[a], (*p)[a]);
      }
    for (int a = 0; a < 3; ++a) n_[a] = static_cast<int>((hi[a] - lo_[a]) / h_) + 1;
    start_.assign(static_cast<size_t>(n_[0]) * n_[1] * n_[2] + 1, 0);
    for (const Vec3* p : pts_) ++start_[bucket(*p) + 1];
    for (size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    order_.resize(pts_.size());
    std::vector<unsigned> fill(start_.begin(), start_.end() - 1);
    for (size_t i = 0; i < pts_.size(); ++i) order_[fill[bucket(*pts_[i])]++] = static_cast<unsigned>(i);
  }

  template <class F>
  void query(const Vec3& x, double r, F&& f) const {
    if (pts_.empty()) return;
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::max(0, static_cast<int>(std::floor((x[a] - r - lo_[a]) / h_)));
      hi[a] = std::min(n_[a] - 1, static_cast<int>(std::floor((x[a] + r - lo_[a]) / h_)));
    }
    const double r2 = r * r;
    for (int k = lo[2]; k <= hi[2]; ++k)
      for (int j = lo[1]; j <= hi[1]; ++j)
        for (int i = lo[0]; i <= hi[0]; ++i) {
          const size_t b = i + static_cast<size_t>(n_[0]) * (j + static_cast<size_t>(n_[1]) * k);
          for (unsigned s = start_[b]; s < start_[b + 1]; ++s) {
            const unsigned idx = order_[s];
            const Vec3 d = *pts_[idx] - x;
            const double d2 = dot(d, d);
            if (d2 <= r2) f(idx, d2);
          }
        }
  }

 private:
  size_t bucket(const Vec3& p) const {
    int c[3];
    for (int a = 0; a < 3; ++a) c[a] = std::min(n_[a] - 1, std::max(0, static_cast<int>((p[a] - lo_[a]) / h_)));
    return c[0] + static_cast<size_t>(n_[0]) * (c[1] + static_cast<size_t>(n_[1]) * c[2]);
  }
  std::vector<const Vec3*> pts_;
  double h_;
  Vec3 lo_;
  int n_[3] = {0, 0, 0};
  std::vector<unsigned> start_, order_;
};

}  // namespace ghostflip
