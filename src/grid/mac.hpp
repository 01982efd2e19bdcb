#pragma once
// A MAC vector field: one face field per axis.
#include <array>
#include <cmath>

#include "src/grid/field.hpp"

namespace ghostflip::grid {

using core::Vec3;

struct MacField {
  std::array<Field, 3> f;
  Field& operator[](int a) { return f[a]; }
  const Field& operator[](int a) const { return f[a]; }

  /// Whether the components hold storage (a default MacField has none).
  bool empty() const { return f[0].size() == 0; }
};

/// Trilinear interpolation of a field at x (physical coordinates). The eight
/// samples must lie in the field's ghosted box; indices are clamped to it,
/// which on the domain boundary extends the field constantly.
inline double interpolate(const Field& f, const Vec3& x, double inv_dx) {
  const Stagger s = f.stagger();
  const Box3i& g = f.ghosted();
  int base[3];
  double w[3];
  for (int a = 0; a < 3; ++a) {
    const double gx = x[a] * inv_dx - sample_offset(s, a);
    int i = core::floor_int(gx);
    double t = gx - i;
    if (i < g.lo[a]) {
      i = g.lo[a];
      t = 0;
    }
    if (i >= g.hi[a] - 1) {
      i = g.hi[a] - 2;
      t = (gx >= g.hi[a] - 1) ? 1.0 : t;
    }
    base[a] = i;
    w[a] = t;
  }
  const double* p = f.data() + f.at(base[0], base[1], base[2]);
  const long long sy = f.stride(1), sz = f.stride(2);
  const double c00 = p[0] + w[0] * (p[1] - p[0]);
  const double c10 = p[sy] + w[0] * (p[sy + 1] - p[sy]);
  const double c01 = p[sz] + w[0] * (p[sz + 1] - p[sz]);
  const double c11 = p[sy + sz] + w[0] * (p[sy + sz + 1] - p[sy + sz]);
  const double c0 = c00 + w[1] * (c10 - c00);
  const double c1 = c01 + w[1] * (c11 - c01);
  return c0 + w[2] * (c1 - c0);
}

inline Vec3 interpolate(const MacField& u, const Vec3& x, double inv_dx) {
  return {interpolate(u[0], x, inv_dx), interpolate(u[1], x, inv_dx), interpolate(u[2], x, inv_dx)};
}

}  // namespace ghostflip::grid
