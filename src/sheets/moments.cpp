#include "src/sheets/moments.hpp"

#include <algorithm>

#include "src/core/simd.hpp"

namespace ghostflip::sheets {

using core::Vec3;

namespace {

/// Eq. 1-3 and Eq. 11 sums of one particle: sum w, sum m w, and the first and
/// second moments of w (p_j - p_i), over n neighbours (per-axis positions X,
/// Y, Z, masses M). W_smooth = max(0, 1 - r^2/h^2) gives the points beyond h
/// weight zero, so the loop has no branch and vectorises (the reductions may
/// be reordered: round-off only); the entry points below are GF_CLONES.
template <class T>
__attribute__((always_inline)) inline void accumulate_in(Moments& r, const T* X, const T* Y, const T* Z, const T* M,
                                                         size_t n, T xi, T yi, T zi, T inv_h2) {
  T ws = 0, rho = 0, sx = 0, sy = 0, sz = 0, sxx = 0, syy = 0, szz = 0, sxy = 0, sxz = 0, syz = 0;
#pragma omp simd reduction(+ : ws, rho, sx, sy, sz, sxx, syy, szz, sxy, sxz, syz)
  for (size_t k = 0; k < n; ++k) {
    const T dx = X[k] - xi, dy = Y[k] - yi, dz = Z[k] - zi;
    const T w = std::max(T(0), T(1) - (dx * dx + dy * dy + dz * dz) * inv_h2);  // W_smooth (Eq. 3)
    ws += w;
    rho += M[k] * w;
    sx += w * dx;
    sy += w * dy;
    sz += w * dz;
    sxx += w * dx * dx;
    syy += w * dy * dy;
    szz += w * dz * dz;
    sxy += w * dx * dy;
    sxz += w * dx * dz;
    syz += w * dy * dz;
  }
  r.ws += ws;
  r.rho += rho;
  r.m1[0] += sx;
  r.m1[1] += sy;
  r.m1[2] += sz;
  r.m2[0] += sxx;
  r.m2[1] += syy;
  r.m2[2] += szz;
  r.m2[3] += sxy;
  r.m2[4] += sxz;
  r.m2[5] += syz;
}

}  // namespace

GF_CLONES void accumulate(Moments& r, const double* X, const double* Y, const double* Z, const double* M, size_t n,
                          const Vec3& xi, double inv_h2) {
  accumulate_in<double>(r, X, Y, Z, M, n, xi.x, xi.y, xi.z, inv_h2);
}
/// The same in single precision, twice the lanes, on coordinates relative to
/// a nearby origin (see SheetStage::anisotropy for when it decides).
GF_CLONES void accumulate(Moments& r, const float* X, const float* Y, const float* Z, const float* M, size_t n,
                          float xi, float yi, float zi, float inv_h2) {
  accumulate_in<float>(r, X, Y, Z, M, n, xi, yi, zi, inv_h2);
}

/// The weighted covariance about the weighted mean (Eq. 1, 2); ws > 0.
Eigen::Matrix3d covariance(const Moments& s) {
  const Eigen::Vector3d mean(s.m1[0] / s.ws, s.m1[1] / s.ws, s.m1[2] / s.ws);
  Eigen::Matrix3d C;
  C << s.m2[0], s.m2[3], s.m2[4], s.m2[3], s.m2[1], s.m2[5], s.m2[4], s.m2[5], s.m2[2];
  return C / s.ws - mean * mean.transpose();
}

/// sigma3/sigma1 of C (Eq. 4).
double stretch_ratio(const Eigen::Matrix3d& C) {
  // Closed form for 3x3 (Eigen's computeDirect): several times cheaper than
  // the iterative solver; its error, relative to sigma1, is far below what
  // the alpha2 threshold resolves.
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(C, Eigen::EigenvaluesOnly);
  const double s_max = es.eigenvalues()(2), s_min = std::max(0.0, es.eigenvalues()(0));
  return s_max > 0 ? s_min / s_max : 1.0;  // a lone particle is not a sheet
}
double stretch_ratio(const Moments& s) {
  return s.ws > 0 ? stretch_ratio(covariance(s)) : 1.0;
}

}  // namespace ghostflip::sheets
