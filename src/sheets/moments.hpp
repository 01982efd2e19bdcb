#pragma once
// The neighbourhood sums of the sheet stage (Eq. 1-3 and Eq. 11), the
// covariance they give and its eigenvalue ratio (Eq. 4), on plain arrays with
// no ranks, MPI or PETSc: the sheet stage calls them, and the GPU kernel
// (src/gpu/) is checked against them by a program that runs where neither is
// installed.
#include <Eigen/Dense>
#include <cstddef>

#include "src/core/vec3.hpp"

namespace ghostflip::sheets {

/// Sums over a particle's neighbours j with w = W_smooth(p_j - p_i, h):
/// sum w, sum m_j w (the density, Eq. 11), and the first and second moments
/// of w (p_j - p_i) (Eq. 1-2), m2 as xx yy zz xy xz yz.
struct Moments {
  double ws = 0, rho = 0, m1[3] = {0, 0, 0}, m2[6] = {0, 0, 0, 0, 0, 0};
};

/// Eq. 1-3 and Eq. 11 sums of one particle at xi over n neighbours
/// (per-axis positions X, Y, Z, masses M), added into r: W_smooth = max(0,
/// 1 - r^2/h^2) (Eq. 3), inv_h2 = 1/h^2. The reductions are vectorised, so
/// their order, and the round-off, depends on the CPU the clone runs on.
void accumulate(Moments& r, const double* X, const double* Y, const double* Z, const double* M, size_t n,
                const core::Vec3& xi, double inv_h2);
/// The same in single precision, on coordinates relative to a nearby origin
/// (SheetStage::anisotropy says when that cannot change the answer).
void accumulate(Moments& r, const float* X, const float* Y, const float* Z, const float* M, size_t n, float xi,
                float yi, float zi, float inv_h2);
/// The weighted covariance about the weighted mean (Eq. 1, 2); s.ws > 0.
Eigen::Matrix3d covariance(const Moments& s);
/// sigma3/sigma1 of C (Eq. 4), by the closed form for 3 x 3; 1 for ws = 0.
double stretch_ratio(const Eigen::Matrix3d& C);
double stretch_ratio(const Moments& s);

}  // namespace ghostflip::sheets
