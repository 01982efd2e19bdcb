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

/// The cell and weights of trilinear interpolation at x in a field of
/// stagger s and ghosted box g (interpolate()'s first half).
struct Stencil8 {
  int base[3];
  double w[3];
};
inline Stencil8 stencil8(Stagger s, const Box3i& g, const Vec3& x, double inv_dx) {
  Stencil8 st;
  int* base = st.base;
  double* w = st.w;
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
  return st;
}

/// The trilinear blend of f's eight samples at a stencil.
inline double blend8(const Field& f, const Stencil8& st) {
  const double* w = st.w;
  const double* p = f.data() + f.at(st.base[0], st.base[1], st.base[2]);
  const long long sy = f.stride(1), sz = f.stride(2);
  const double c00 = p[0] + w[0] * (p[1] - p[0]);
  const double c10 = p[sy] + w[0] * (p[sy + 1] - p[sy]);
  const double c01 = p[sz] + w[0] * (p[sz + 1] - p[sz]);
  const double c11 = p[sy + sz] + w[0] * (p[sy + sz + 1] - p[sy + sz]);
  const double c0 = c00 + w[1] * (c10 - c00);
  const double c1 = c01 + w[1] * (c11 - c01);
  return c0 + w[2] * (c1 - c0);
}

/// Trilinear interpolation of a field at x (physical coordinates). The eight
/// samples must lie in the field's ghosted box; indices are clamped to it,
/// which on the domain boundary extends the field constantly.
inline double interpolate(const Field& f, const Vec3& x, double inv_dx) {
  return blend8(f, stencil8(f.stagger(), f.ghosted(), x, inv_dx));
}

inline Vec3 interpolate(const MacField& u, const Vec3& x, double inv_dx) {
  return {interpolate(u[0], x, inv_dx), interpolate(u[1], x, inv_dx), interpolate(u[2], x, inv_dx)};
}

/// u and v at x, for two MAC fields of the same layout (G2P's new and old
/// velocities): each axis's stencil is computed once. The same values, bit
/// for bit, as two interpolate() calls.
inline void interpolate_pair(const MacField& u, const MacField& v, const Vec3& x, double inv_dx, Vec3& ux, Vec3& vx) {
  for (int a = 0; a < 3; ++a) {
    const Stencil8 st = stencil8(u[a].stagger(), u[a].ghosted(), x, inv_dx);
    ux[a] = blend8(u[a], st);
    vx[a] = blend8(v[a], st);
  }
}

}  // namespace ghostflip::grid
