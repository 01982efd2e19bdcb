#include "src/transfer/kernels.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ghostflip::transfer {

using core::Box3i;
using core::floor_int;
using core::Vec3;
using grid::Field;
using grid::sample_offset;
using grid::Stagger;

namespace {
/// One particle's deposit into one face field: the interior case of
/// deposit_trilinear with its base and weights given.
inline void scatter8(const int base[3], const double t[3], double m, double mu, Field& mom, Field& wsum) {
  const long long sy = mom.stride(1), sz = mom.stride(2);
  const long long o = mom.at(base[0], base[1], base[2]);
  double* pm = mom.data();
  double* pw = wsum.data();
  for (int dk = 0; dk < 2; ++dk)
    for (int dj = 0; dj < 2; ++dj) {
      const double wjk = (dj ? t[1] : 1 - t[1]) * (dk ? t[2] : 1 - t[2]);
      const long long r = o + dj * sy + dk * sz;
      const double w0 = (1 - t[0]) * wjk, w1 = t[0] * wjk;
      pm[r] += w0 * mu;
      pw[r] += w0 * m;
      pm[r + 1] += w1 * mu;
      pw[r + 1] += w1 * m;
    }
}
/// The same near the domain edge, where some of the eight samples do not
/// exist.
inline void scatter8_edge(const int base[3], const double t[3], double m, double mu, Field& mom, Field& wsum) {
  const Box3i& g = mom.ghosted();
  for (int dk = 0; dk < 2; ++dk)
    for (int dj = 0; dj < 2; ++dj)
      for (int di = 0; di < 2; ++di) {
        const int i = base[0] + di, j = base[1] + dj, k = base[2] + dk;
        if (!g.contains(i, j, k)) continue;
        const double w = (di ? t[0] : 1 - t[0]) * (dj ? t[1] : 1 - t[1]) * (dk ? t[2] : 1 - t[2]);
        mom(i, j, k) += w * mu;
        wsum(i, j, k) += w * m;
      }
}
}  // namespace

void deposit_trilinear(const Particles& p, size_t n0, size_t n1, const std::vector<double>& mass, int a, double inv_dx,
                       Field& mom, Field& wsum) {
  const Box3i& g = mom.ghosted();
  const Stagger s = mom.stagger();
  for (size_t n = n0; n < n1; ++n) {
    const Vec3& x = p.position[n];
    int base[3];
    double t[3];
    bool interior = true;
    for (int c = 0; c < 3; ++c) {
      const double gx = x[c] * inv_dx - sample_offset(s, c);
      base[c] = floor_int(gx);
      t[c] = gx - base[c];
      interior = interior && base[c] >= g.lo[c] && base[c] + 1 < g.hi[c];
    }
    const double m = mass[n], mu = m * p.velocity[n][a];
    if (interior)
      scatter8(base, t, m, mu, mom, wsum);
    else
      scatter8_edge(base, t, m, mu, mom, wsum);
  }
}

void deposit_trilinear_mac(const Particles& p, const std::vector<double>& mass, double inv_dx, MacField& mom,
                           MacField& wsum) {
  // The fields are the decomposition's (make_mac): each face field over its
  // own stagger, the weights over the same box as the momenta.
  for (int a = 0; a < 3; ++a)
    if (mom[a].stagger() != grid::face_stagger(a) || wsum[a].ghosted().lo != mom[a].ghosted().lo ||
        wsum[a].ghosted().hi != mom[a].ghosted().hi)
      throw std::logic_error("deposit_trilinear_mac: the face fields are not a MAC grid's");
  for (size_t n = 0; n < p.size(); ++n) {
    const Vec3& x = p.position[n];
    // Along axis c: the normal field's stencil (offset 0) and the
    // tangential pair's (offset 1/2), as deposit_trilinear computes them.
    int b0[3], b5[3];
    double t0[3], t5[3];
    for (int c = 0; c < 3; ++c) {
      const double g0 = x[c] * inv_dx - 0.0, g5 = x[c] * inv_dx - 0.5;
      b0[c] = floor_int(g0);
      t0[c] = g0 - b0[c];
      b5[c] = floor_int(g5);
      t5[c] = g5 - b5[c];
    }
    const double m = mass[n];
    for (int a = 0; a < 3; ++a) {
      int base[3];
      double t[3];
      bool interior = true;
      const Box3i& g = mom[a].ghosted();
      for (int c = 0; c < 3; ++c) {
        base[c] = c == a ? b0[c] : b5[c];
        t[c] = c == a ? t0[c] : t5[c];
        interior = interior && base[c] >= g.lo[c] && base[c] + 1 < g.hi[c];
      }
      const double mu = m * p.velocity[n][a];
      if (interior)
        scatter8(base, t, m, mu, mom[a], wsum[a]);
      else
        scatter8_edge(base, t, m, mu, mom[a], wsum[a]);
    }
  }
}

void deposit_sharp(const Particles& p, size_t n0, size_t n1, const std::vector<double>& mass, int a, double dx,
                   const P2GKernel& k, Field& mom, Field& wsum) {
  const Box3i& g = mom.ghosted();
  const Stagger s = mom.stagger();
  const double inv_dx = 1.0 / dx, hr = k.h * inv_dx;
  for (size_t n = n0; n < n1; ++n) {
    const Vec3& x = p.position[n];
    int lo[3], hi[3];
    double gx[3];
    for (int c = 0; c < 3; ++c) {
      gx[c] = x[c] * inv_dx - sample_offset(s, c);
      lo[c] = std::max(g.lo[c], static_cast<int>(std::ceil(gx[c] - hr)));
      hi[c] = std::min(g.hi[c] - 1, floor_int(gx[c] + hr));
    }
    const double m = mass[n], mu = m * p.velocity[n][a];
    for (int kk = lo[2]; kk <= hi[2]; ++kk)
      for (int j = lo[1]; j <= hi[1]; ++j)
        for (int i = lo[0]; i <= hi[0]; ++i) {
          const double rx = (i - gx[0]) * dx, ry = (j - gx[1]) * dx, rz = (kk - gx[2]) * dx;
          const double w = w_sharp(rx * rx + ry * ry + rz * rz, k.h, k.clamp);
          if (w <= 0) continue;
          mom(i, j, kk) += w * mu;
          wsum(i, j, kk) += w * m;
        }
  }
}

void grid_to_particles(Particles& p, const MacField& u, const MacField& u_old, double flip_ratio, double dx) {
  const double inv_dx = 1.0 / dx;
  for (size_t n = 0; n < p.size(); ++n) {
    Vec3 un, uo;
    grid::interpolate_pair(u, u_old, p.position[n], inv_dx, un, uo);
    p.velocity[n] = flip_blend(p.velocity[n], un, uo, flip_ratio);
  }
}

}  // namespace ghostflip::transfer
