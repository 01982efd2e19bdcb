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
/// One axis of a stencil: the lower sample's index and the weight of the
/// upper, at grid coordinate gx, clamped to the samples lo .. hi - 1.
inline void stencil_axis(double gx, int lo, int hi, int& base, double& w) {
  int i = core::floor_int(gx);
  double t = gx - i;
  if (i < lo) {
    i = lo;
    t = 0;
  }
  if (i >= hi - 1) {
    i = hi - 2;
    t = (gx >= hi - 1) ? 1.0 : t;
  }
  base = i;
  w = t;
}
inline Stencil8 stencil8(Stagger s, const Box3i& g, const Vec3& x, double inv_dx) {
  Stencil8 st;
  for (int a = 0; a < 3; ++a) stencil_axis(x[a] * inv_dx - sample_offset(s, a), g.lo[a], g.hi[a], st.base[a], st.w[a]);
  return st;
}

/// The three stencils of a MAC field at x. Along axis c the face field of c
/// samples at offset 0 and the other two at 1/2, over the same ghosted
/// extent (the cells'), so two axis stencils per axis serve all three
/// fields: six floors where three stencil8() calls take nine (G2P and the
/// advection take three MAC samples per particle and substep). The same
/// stencils, bit for bit, as stencil8() on each field.
struct MacStencil {
  Stencil8 s[3];
};
inline MacStencil mac_stencil(const MacField& u, const Vec3& x, double inv_dx) {
  MacStencil m;
  for (int c = 0; c < 3; ++c) {
    const double gx = x[c] * inv_dx;
    const Box3i& gn = u[c].ghosted();  // the normal field's extent along c
    stencil_axis(gx, gn.lo[c], gn.hi[c], m.s[c].base[c], m.s[c].w[c]);
    const int o1 = (c + 1) % 3, o2 = (c + 2) % 3;
    const Box3i& gt = u[o1].ghosted();  // a tangential field's, the same for both
    stencil_axis(gx - 0.5, gt.lo[c], gt.hi[c], m.s[o1].base[c], m.s[o1].w[c]);
    m.s[o2].base[c] = m.s[o1].base[c];
    m.s[o2].w[c] = m.s[o1].w[c];
  }
  return m;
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
  const MacStencil m = mac_stencil(u, x, inv_dx);
  return {blend8(u[0], m.s[0]), blend8(u[1], m.s[1]), blend8(u[2], m.s[2])};
}

/// u and v at x, for two MAC fields of the same layout (G2P's new and old
/// velocities): each axis's stencil is computed once. The same values, bit
/// for bit, as two interpolate() calls.
inline void interpolate_pair(const MacField& u, const MacField& v, const Vec3& x, double inv_dx, Vec3& ux, Vec3& vx) {
  const MacStencil m = mac_stencil(u, x, inv_dx);
  for (int a = 0; a < 3; ++a) {
    ux[a] = blend8(u[a], m.s[a]);
    vx[a] = blend8(v[a], m.s[a]);
  }
}

}  // namespace ghostflip::grid
