#pragma once
// Small fixed-size value types shared by every module.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

namespace ghostflip::core {

/// floor(x) as an int, for |x| < 2^31: a cast and a compare, where std::floor
/// is a library call on baseline x86-64 (no SSE4.1 rounding instruction).
/// Cell and bucket lookups do this per particle in every pass.
inline int floor_int(double x) {
  const int i = static_cast<int>(x);
  return i - (x < static_cast<double>(i));
}

/// A 3-vector of doubles (positions, velocities, gravity).
struct Vec3 {
  double x = 0, y = 0, z = 0;
  constexpr double& operator[](int a) { return a == 0 ? x : (a == 1 ? y : z); }
  constexpr double operator[](int a) const { return a == 0 ? x : (a == 1 ? y : z); }
  constexpr Vec3& operator+=(const Vec3& o) {
    x += o.x;
    y += o.y;
    z += o.z;
    return *this;
  }
  constexpr Vec3& operator-=(const Vec3& o) {
    x -= o.x;
    y -= o.y;
    z -= o.z;
    return *this;
  }
  constexpr Vec3& operator*=(double s) {
    x *= s;
    y *= s;
    z *= s;
    return *this;
  }
};
constexpr Vec3 operator+(Vec3 a, const Vec3& b) {
  return a += b;
}
constexpr Vec3 operator-(Vec3 a, const Vec3& b) {
  return a -= b;
}
constexpr Vec3 operator*(double s, Vec3 a) {
  return a *= s;
}
constexpr Vec3 operator*(Vec3 a, double s) {
  return a *= s;
}
constexpr double dot(const Vec3& a, const Vec3& b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
inline double norm(const Vec3& a) {
  return std::sqrt(dot(a, a));
}
constexpr Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

/// Integer index triple (cell or face index).
using Index3 = std::array<int, 3>;

/// Half-open box of integer indices [lo, hi) per axis.
struct Box3i {
  Index3 lo{0, 0, 0}, hi{0, 0, 0};
  int extent(int a) const { return hi[a] - lo[a]; }
  long long volume() const { return static_cast<long long>(extent(0)) * extent(1) * extent(2); }
  bool contains(int i, int j, int k) const {
    return i >= lo[0] && i < hi[0] && j >= lo[1] && j < hi[1] && k >= lo[2] && k < hi[2];
  }
  bool empty() const { return extent(0) <= 0 || extent(1) <= 0 || extent(2) <= 0; }
  /// m more indices on every side; an empty box stays empty.
  Box3i grown(int m) const {
    if (empty()) return *this;
    Box3i b = *this;
    for (int a = 0; a < 3; ++a) {
      b.lo[a] -= m;
      b.hi[a] += m;
    }
    return b;
  }
  /// The indices in both boxes (empty, with hi = lo, where they do not meet).
  Box3i clipped_to(const Box3i& o) const {
    Box3i b;
    for (int a = 0; a < 3; ++a) {
      b.lo[a] = std::max(lo[a], o.lo[a]);
      b.hi[a] = std::max(b.lo[a], std::min(hi[a], o.hi[a]));
    }
    return b;
  }
};

/// The cells of side dx (anchored at the origin) that hold the points of
/// the coordinate extent [lo, hi]; empty when lo > hi (no points).
inline Box3i cells_spanning(const Vec3& lo, const Vec3& hi, double dx) {
  Box3i b;
  if (lo.x > hi.x || lo.y > hi.y || lo.z > hi.z) return b;
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = floor_int(lo[a] / dx);
    b.hi[a] = floor_int(hi[a] / dx) + 1;
  }
  return b;
}

}  // namespace ghostflip::core
