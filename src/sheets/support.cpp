#include "src/sheets/support.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace ghostflip::sheets {

using core::Vec3;

namespace {

constexpr int kXX = 0, kYY = 1, kZZ = 2, kXY = 3, kXZ = 4, kYZ = 5;
constexpr int kPair[6][2] = {{0, 0}, {1, 1}, {2, 2}, {0, 1}, {0, 2}, {1, 2}};

/// Adds s * (a b^T + b a^T) / 2 (symmetric) to the second moments.
void add_outer(Moments& mo, double s, const Vec3& a, const Vec3& b) {
  for (int q = 0; q < 6; ++q) {
    const int i = kPair[q][0], j = kPair[q][1];
    mo.m2[q] += 0.5 * s * (a[i] * b[j] + b[i] * a[j]);
  }
}

/// One plane: a slice of the ball at depth u in [d, h] below the particle
/// holds int (1 - r^2/h^2) dA = pi (h^2 - u^2)^2 / (2 h^2) of weight and
/// pi (h^2 - u^2)^3 / (12 h^2) of second moment along each in-plane axis;
/// the integrals over u are polynomials. Two planes through the particle (d
/// = 0, opposite normals) give the whole ball, 8 pi h^3 / 15 (test
/// SupportMoments).
void add_half_space(Moments& mo, const Plane& pl, double h, double scale, double m0, double sign) {
  const double h2 = h * h, c = sign * M_PI / (2 * h2) * scale;
  auto I0 = [&](double u) {
    const double u2 = u * u;
    return u * (h2 * h2 - 2 * h2 * u2 / 3 + u2 * u2 / 5);
  };
  auto I2 = [&](double u) {
    const double u2 = u * u;
    return u * u2 * (h2 * h2 / 3 - 2 * h2 * u2 / 5 + u2 * u2 / 7);
  };
  auto J = [&](double u) {
    const double u2 = u * u;
    return u * (h2 * h2 * h2 - h2 * h2 * u2 + 3 * h2 * u2 * u2 / 5 - u2 * u2 * u2 / 7);
  };
  const double d = pl.d, e = h2 - d * d;
  const double ws = c * (I0(h) - I0(d));
  const double first = c * e * e * e / 6;  // int u w over the slices, along -n
  const double normal = c * (I2(h) - I2(d)), lateral = c / 6 * (J(h) - J(d));
  mo.ws += ws;
  mo.rho += m0 * ws;
  for (int a = 0; a < 3; ++a) mo.m1[a] -= first * pl.n[a];
  for (int q = 0; q < 6; ++q) {
    const int i = kPair[q][0], j = kPair[q][1];
    mo.m2[q] += (normal - lateral) * pl.n[i] * pl.n[j] + (i == j ? lateral : 0.0);
  }
}

/// Gauss-Legendre nodes and weights on [-1, 1].
void gauss_legendre(int n, std::vector<double>& x, std::vector<double>& w) {
  x.resize(n);
  w.resize(n);
  for (int i = 0; i < n; ++i) {
    double z = std::cos(M_PI * (i + 0.75) / (n + 0.5)), dp = 0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1, p1 = 0;
      for (int k = 1; k <= n; ++k) {
        const double p2 = p1;
        p1 = p0;
        p0 = ((2 * k - 1) * z * p1 - (k - 1) * p2) / k;
      }
      dp = n * (z * p0 - p1) / (z * z - 1);
      const double dz = p0 / dp;
      z -= dz;
      if (std::abs(dz) < 1e-15) break;
    }
    x[i] = z;
    w[i] = 2 / ((1 - z * z) * dp * dp);
  }
}

/// The quarter-space of two perpendicular planes, in the unit ball (h = 1):
/// the region p > d1, q > d2 (p, q the depths below the two planes, c along
/// their edge), as a table over (d1, d2) in [0, 1]^2. The integral over c is
/// exact: with C = sqrt(1 - p^2 - q^2), int (1 - r^2) dc = 4/3 C^3 and int
/// c^2 (1 - r^2) dc = 4/15 C^5; the one over (p, q) is Gauss-Legendre.
/// Entries: W, P, Q, PP, QQ, PQ, CC (sums of w, w p, ..., w c^2).
class QuarterTable {
 public:
  static constexpr int kN = 64;  // intervals per axis: bilinear error ~ (1/64)^2 of the curvature
  static const QuarterTable& get() {
    static const QuarterTable t;
    return t;
  }
  /// Bilinear interpolation at (d1, d2) (units of h).
  std::array<double, 7> at(double d1, double d2) const {
    const double x = std::clamp(d1, 0.0, 1.0) * kN, y = std::clamp(d2, 0.0, 1.0) * kN;
    const int i = std::min(static_cast<int>(x), kN - 1), j = std::min(static_cast<int>(y), kN - 1);
    const double tx = x - i, ty = y - j;
    std::array<double, 7> out;
    for (int m = 0; m < 7; ++m)
      out[m] = (1 - tx) * (1 - ty) * v_[i][j][m] + tx * (1 - ty) * v_[i + 1][j][m] + (1 - tx) * ty * v_[i][j + 1][m] +
               tx * ty * v_[i + 1][j + 1][m];
    return out;
  }

 private:
  QuarterTable() {
    std::vector<double> gx, gw;
    gauss_legendre(32, gx, gw);
    for (int i = 0; i <= kN; ++i)
      for (int j = 0; j <= kN; ++j) {
        const double d1 = static_cast<double>(i) / kN, d2 = static_cast<double>(j) / kN;
        std::array<double, 7> s{};
        const double p_hi = d2 < 1 ? std::sqrt(1 - d2 * d2) : 0;
        if (d1 < p_hi) {
          for (size_t a = 0; a < gx.size(); ++a) {
            const double p = d1 + (p_hi - d1) * (gx[a] + 1) / 2, wp = gw[a] * (p_hi - d1) / 2;
            const double q_hi = std::sqrt(std::max(0.0, 1 - p * p));
            if (q_hi <= d2) continue;
            for (size_t b = 0; b < gx.size(); ++b) {
              const double q = d2 + (q_hi - d2) * (gx[b] + 1) / 2, wq = gw[b] * (q_hi - d2) / 2;
              const double C2 = std::max(0.0, 1 - p * p - q * q), C3 = C2 * std::sqrt(C2);
              const double f = wp * wq * 4.0 / 3.0 * C3, fcc = wp * wq * 4.0 / 15.0 * C3 * C2;
              s[0] += f;
              s[1] += f * p;
              s[2] += f * q;
              s[3] += f * p * p;
              s[4] += f * q * q;
              s[5] += f * p * q;
              s[6] += fcc;
            }
          }
        }
        v_[i][j] = s;
      }
  }
  std::array<double, 7> v_[kN + 1][kN + 1];
};

/// Adds sign times the quarter-space of two perpendicular planes.
void add_quarter(Moments& mo, const Plane& a, const Plane& b, double h, double scale, double m0, double sign) {
  const std::array<double, 7> t = QuarterTable::get().at(a.d / h, b.d / h);
  const double h3 = h * h * h * scale * sign, h4 = h3 * h, h5 = h4 * h;
  const Vec3 e1 = a.n, e2 = b.n, e3 = cross(e1, e2);
  // Offsets r = -p e1 - q e2 + c e3 (p, q the depths into the solids).
  mo.ws += t[0] * h3;
  mo.rho += m0 * t[0] * h3;
  for (int k = 0; k < 3; ++k) mo.m1[k] -= (t[1] * e1[k] + t[2] * e2[k]) * h4;
  add_outer(mo, t[3] * h5, e1, e1);
  add_outer(mo, t[4] * h5, e2, e2);
  add_outer(mo, t[6] * h5, e3, e3);
  add_outer(mo, 2 * t[5] * h5, e1, e2);
}

/// Quadrature points of the ball (units of h): centres of a grid of n^3
/// cubes over [-1, 1]^3 inside the ball, with weight (1 - r^2) times the
/// cube's volume.
struct BallPoint {
  double x, y, z, w;
};
std::vector<BallPoint> ball_points(int n) {
  std::vector<BallPoint> v;
  const double s = 2.0 / n, vol = s * s * s;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const double x = -1 + (i + 0.5) * s, y = -1 + (j + 0.5) * s, z = -1 + (k + 0.5) * s;
        const double r2 = x * x + y * y + z * z;
        if (r2 < 1) v.push_back({x, y, z, (1 - r2) * vol});
      }
  return v;
}

void add_point(Moments& mo, double w, double x, double y, double z, double m0) {
  mo.ws += w;
  mo.rho += m0 * w;
  mo.m1[0] += w * x;
  mo.m1[1] += w * y;
  mo.m1[2] += w * z;
  mo.m2[kXX] += w * x * x;
  mo.m2[kYY] += w * y * y;
  mo.m2[kZZ] += w * z * z;
  mo.m2[kXY] += w * x * y;
  mo.m2[kXZ] += w * x * z;
  mo.m2[kYZ] += w * y * z;
}

}  // namespace

void add_support(Moments& mo, const std::vector<Plane>& planes, double h, double d0, double m0) {
  if (planes.empty()) return;
  const double scale = 1 / (d0 * d0 * d0);  // particles per volume
  // Inclusion-exclusion: every half-space, less every pair's overlap where
  // it has a closed form (perpendicular planes: the quarter-space table;
  // facing planes: no overlap in the ball). What is left, the overlaps of
  // three planes and of pairs at other angles, goes to the quadrature below.
  bool residual = planes.size() > 2;
  std::vector<std::array<char, 8>> exact(planes.size(), std::array<char, 8>{});
  for (size_t i = 0; i < planes.size(); ++i) {
    add_half_space(mo, planes[i], h, scale, m0, 1.0);
    for (size_t j = 0; j < i; ++j) {
      const double c = dot(planes[i].n, planes[j].n);
      if (std::abs(c) < 1e-9) {
        add_quarter(mo, planes[i], planes[j], h, scale, m0, -1.0);
        exact[i][j] = 1;
      } else if (c < -1 + 1e-9) {
        exact[i][j] = 1;  // facing half-spaces do not meet: d_i, d_j >= 0
      } else {
        residual = true;
      }
    }
  }
  if (!residual) return;
  // The quadrature of 1_union - (sum 1_i - sum over the exact pairs 1_i 1_j),
  // nonzero only where three half-spaces meet or a pair is at another angle.
  // Memberships ramp linearly over one cube width so that the sum is
  // continuous in the particle's position; 16^3 cubes (a coarser grid was
  // 3% off at a box corner, test WallSupportGivesTheBulkDensityAtAWall).
  static const std::vector<BallPoint> pts = ball_points(16);
  const double cell = 2.0 / 16, w_scale = h * h * h * scale;
  std::vector<double> f(planes.size());
  for (const BallPoint& q : pts) {
    double in_union = 0, counted = 0;
    for (size_t i = 0; i < planes.size(); ++i) {
      const double s = q.x * planes[i].n.x + q.y * planes[i].n.y + q.z * planes[i].n.z + planes[i].d / h;
      f[i] = std::clamp(0.5 - s / cell, 0.0, 1.0);
      in_union = std::max(in_union, f[i]);
      counted += f[i];
      for (size_t j = 0; j < i; ++j)
        if (exact[i][j]) counted -= std::min(f[i], f[j]);
    }
    const double r = in_union - counted;
    if (r != 0) add_point(mo, r * q.w * w_scale, q.x * h, q.y * h, q.z * h, m0);
  }
}

Moments support_by_quadrature(const std::vector<Plane>& planes, double h, double d0, double m0, int n) {
  Moments mo;
  const double w_scale = h * h * h / (d0 * d0 * d0);
  for (const BallPoint& q : ball_points(n)) {
    bool in = false;
    for (const Plane& pl : planes) in = in || q.x * pl.n.x + q.y * pl.n.y + q.z * pl.n.z + pl.d / h < 0;
    if (in) add_point(mo, q.w * w_scale, q.x * h, q.y * h, q.z * h, m0);
  }
  return mo;
}

}  // namespace ghostflip::sheets
