// P2G then G2P: a uniform velocity comes back exactly (both kernels), an affine
// one exactly in the interior with the trilinear kernel on a regular seed;
// P2G itself against Eq. 10 evaluated directly (unequal masses, unrelated
// velocities, both kernels).
#include <gtest/gtest.h>
#include <petscsys.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <limits>

#include "src/transfer/transfer.hpp"
#include "tests/common/namespaces.hpp"

namespace {
GridGeometry geometry() {
  return GridGeometry{{16, 16, 16}, 1.0 / 16};
}

// Regular 2x2x2 seed per cell; jitter and mass variation break the symmetry
// that makes an affine field exact, so the affine test turns both off.
Particles seed(const Decomposition& dec, double jitter, double mass_variation = 0.1) {
  Particles p;
  const double dx = dec.geometry().dx, d0 = dx / 2;
  long long id = 0;
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) {
    for (int c = 0; c < 8; ++c) {
      const int s[3] = {c & 1, (c >> 1) & 1, (c >> 2) & 1};
      const int idx[3] = {i, j, k};
      Vec3 x;
      for (int a = 0; a < 3; ++a)
        x[a] = idx[a] * dx + (s[a] + 0.5) * d0 + jitter * d0 * std::sin(1.7 * (id + 1) * (a + 1));
      p.push_back(x, {}, 1.0 + mass_variation * std::cos(double(id)), id);
      ++id;
    }
  });
  return p;
}

Vec3 affine(const Vec3& x) {
  return {0.3 + 0.5 * x.x - 0.2 * x.y + 0.1 * x.z, -1.0 + 0.25 * x.x + 0.7 * x.z, 2.0 - 0.4 * x.y + 0.3 * x.z};
}

double max_error(const Decomposition& dec, Particles& p, const P2GKernel& k, Vec3 (*field)(const Vec3&),
                 int margin_cells) {
  for (size_t n = 0; n < p.size(); ++n) p.velocity[n] = field(p.position[n]);
  MacField u = dec.make_mac(), w = dec.make_mac(), zero = dec.make_mac(0.0);
  particles_to_grid(p, p.mass, k, dec, u, w);
  extrapolate(u, dec.halo(), dec);
  Particles q = p;
  grid_to_particles(q, u, zero, 0.0, dec.geometry().dx);  // PIC: v = u(x)
  const double L = 1.0, m = margin_cells * dec.geometry().dx;
  double err = 0;
  for (size_t n = 0; n < q.size(); ++n) {
    const Vec3& x = q.position[n];
    if (x.x < m || x.y < m || x.z < m || x.x > L - m || x.y > L - m || x.z > L - m) continue;
    err = std::max(err, norm(q.velocity[n] - field(x)));
  }
  return dec.max(err);
}

Vec3 uniform(const Vec3&) {
  return {0.7, -1.3, 0.4};
}
}  // namespace

// Round-off: a face value is a ratio of sums of at most 64 deposits, then
// interpolated from 8 faces, of velocities up to 3 m/s: at most
// (64 + 8) * 2.2e-16 * 3 = 5e-14 (measured: about 1e-15).
constexpr double kRoundoff = 5e-14;

TEST(Transfer, UniformVelocityTrilinearExact) {
  Decomposition dec(geometry(), 3);
  Particles p = seed(dec, 0.3);
  const double err = max_error(dec, p, P2GKernel{}, uniform, 0);
  int rank = 0;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  if (rank == 0) std::printf("figure: uniform P2G/G2P error %.2e\n", err);
  EXPECT_LT(err, kRoundoff);
}

TEST(Transfer, UniformVelocitySharpExact) {
  Decomposition dec(geometry(), 3);
  Particles p = seed(dec, 0.3);
  P2GKernel k{Kernel::Sharp, 1.0 * dec.geometry().dx / 2, 0.1};
  EXPECT_LT(max_error(dec, p, k, uniform, 0), kRoundoff);
}

TEST(Transfer, AffineVelocityTrilinearInterior) {
  Decomposition dec(geometry(), 3);
  Particles p = seed(dec, 0.0, 0.0);
  // Two cells from the walls every face a particle samples has its full,
  // symmetric set of contributing particles, so the weighted mean position
  // is the face position and the affine value is reproduced.
  const double err = max_error(dec, p, P2GKernel{}, affine, 2);
  int rank = 0;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  if (rank == 0) std::printf("figure: affine P2G/G2P error %.2e\n", err);
  EXPECT_LT(err, kRoundoff);
}

TEST(Transfer, SharpKernelClamp) {
  // W_sharp(r, h) = h^2/r^2 - 1, finite at r = 0 through the clamp, zero beyond h.
  EXPECT_DOUBLE_EQ(w_sharp(0.0, 1.0, 0.1), 99.0);
  EXPECT_DOUBLE_EQ(w_sharp(0.25, 1.0, 0.1), 3.0);
  EXPECT_DOUBLE_EQ(w_sharp(1.0, 1.0, 0.1), 0.0);
  EXPECT_DOUBLE_EQ(w_sharp(1.5, 1.0, 0.1), 0.0);
}

namespace {
/// A cluster of particles around the domain centre (where the subdomains of
/// 2 and 4 ranks meet, so halo sums take part) with unequal masses and
/// unrelated velocities; every rank knows all of them and holds its own.
struct Cluster {
  std::vector<Vec3> x, v;
  std::vector<double> m;
};
Cluster cluster(double dx) {
  Cluster c;
  std::uint64_t state = 987654321;
  auto uniform = [&] {  // a fixed sequence on every rank
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * 0x1p-53;
  };
  for (int n = 0; n < 40; ++n) {
    c.x.push_back(Vec3{0.5, 0.5, 0.5} + 1.5 * dx * Vec3{uniform() - 0.5, uniform() - 0.5, uniform() - 0.5});
    c.v.push_back({2 * std::sin(3.0 + 7 * n), 1.5 * std::cos(1.0 + 5 * n), std::sin(2.0 * n) - 0.5});
    c.m.push_back(0.2 + 4 * uniform());  // masses from 0.2 to 4.2: the weights matter
  }
  return c;
}

/// Checks P2G (Eq. 10) on every owned face against the equation evaluated
/// directly over all particles, u_f = sum m_i u_i W(p_i - x_f) / sum m_i W,
/// with the face positions of the MAC grid written out here (an x-face (i,
/// j, k) at (i, j + 1/2, k + 1/2) dx). W(d) is the kernel of a particle
/// offset d from the face. Faces with no weight must be NaN.
void expect_eq10(const Decomposition& dec, const P2GKernel& k, const std::function<double(const Vec3&)>& W) {
  const double dx = dec.geometry().dx;
  const Cluster c = cluster(dx);
  Particles p;
  for (size_t n = 0; n < c.x.size(); ++n)
    if (dec.owns(c.x[n])) p.push_back(c.x[n], c.v[n], c.m[n], static_cast<std::int64_t>(n));
  MacField u = dec.make_mac(), w = dec.make_mac();
  particles_to_grid(p, p.mass, k, dec, u, w);
  double umax = 0;
  for (const Vec3& v : c.v) umax = std::max({umax, std::abs(v.x), std::abs(v.y), std::abs(v.z)});
  long long compared = 0, mixed = 0, bad = 0;
  double worst = 0;
  for (int a = 0; a < 3; ++a)
    for_each(dec.owned(face_stagger(a)), [&](int i, int j, int kk) {
      Vec3 xf{(i + 0.5) * dx, (j + 0.5) * dx, (kk + 0.5) * dx};
      xf[a] -= 0.5 * dx;
      double num = 0, den = 0, num1 = 0, den1 = 0, over = 0;
      int n_in = 0;
      for (size_t n = 0; n < c.x.size(); ++n) {
        const double wn = W(c.x[n] - xf);
        if (wn <= 0) continue;
        ++n_in;
        num += c.m[n] * c.v[n][a] * wn;
        den += c.m[n] * wn;
        num1 += c.v[n][a] * wn;  // the same without the masses, to show that they matter here
        den1 += wn;
        over += c.m[n] * (1 + wn);
      }
      const double got = u[a](i, j, kk);
      if (den == 0) {
        bad += !std::isnan(got);
        return;
      }
      // Round-off: a weighted mean of n values (|u| <= umax) with positive
      // weights: the sums of n products carry (n + 2) eps relative each, so
      // the ratio (2n + 6) eps umax. The kernels: the code and this loop
      // compute W from the same exact offsets (x/dx and the face index are
      // exact binary numbers) but round differently: trilinear two products
      // each side (4 eps relative); W_sharp = h^2/r^2 - 1 cancels near r = h,
      // an absolute error of 4 eps h^2/r^2 = 4 eps (1 + W) each side. Moving
      // the weights by 8 eps (1 + W_i) moves the mean by at most
      // 8 eps 2 umax sum m_i (1 + W_i) / sum m_i W_i.
      const double eps = std::numeric_limits<double>::epsilon();
      const double tol = eps * umax * ((2 * n_in + 6) + 16 * over / den);
      ++compared;
      if (n_in >= 2 && std::abs(num / den - num1 / den1) > 1e-3) ++mixed;
      const double err = std::abs(got - num / den);
      worst = std::max(worst, err / tol);
      if (!(err <= tol)) {
        ++bad;
        ADD_FAILURE() << "axis " << a << " face (" << i << ", " << j << ", " << kk << "): P2G " << got << ", Eq. 10 "
                      << num / den << " (" << n_in << " particles)";
      }
    });
  bad = dec.sum(bad);
  mixed = dec.sum(mixed);
  compared = dec.sum(compared);
  worst = dec.max(worst);
  EXPECT_EQ(bad, 0);
  // Faces of several particles whose mass-weighted mean differs from the
  // plain one by more than 1e-3 (10^10 times the tolerance): a P2G that
  // dropped the masses would fail there (the cluster gives 14 to 102 such
  // faces with these kernels; at least 10 keeps the test meaningful).
  EXPECT_GE(mixed, 10);
  EXPECT_GT(compared, 0);
  if (dec.rank() == 0)
    std::printf("figure: Eq. 10 on %lld faces (%lld of mixed masses), worst %.2g of the round-off bound\n", compared,
                mixed, worst);
}
}  // namespace

TEST(Transfer, P2GTrilinearIsEq10) {
  // Eq. 10 with the trilinear hat W(d) = prod_a max(0, 1 - |d_a|/dx).
  Decomposition dec(geometry(), 3);
  const double dx = dec.geometry().dx;
  expect_eq10(dec, P2GKernel{}, [dx](const Vec3& d) {
    return std::max(0.0, 1 - std::abs(d.x) / dx) * std::max(0.0, 1 - std::abs(d.y) / dx) *
           std::max(0.0, 1 - std::abs(d.z) / dx);
  });
}

TEST(Transfer, P2GSharpIsEq10) {
  // Eq. 10 with W_sharp (Eq. 12) of radius alpha5 d0 (d0 = dx/2; alpha5 = 1,
  // the paper's, and 2), written out from the paper: h^2/|r|^2 - 1 within h.
  // The code clamps |r| from below at 0.1 h (W_sharp is singular at 0); no
  // particle of the cluster comes that close to a face (checked), so the
  // clamp plays no part and this is the paper's kernel.
  Decomposition dec(geometry(), 3);
  const double clamp = 0.1;
  for (const double alpha5 : {1.0, 2.0}) {
    const double h = alpha5 * 0.5 * dec.geometry().dx;
    bool clamped = false;
    expect_eq10(dec, P2GKernel{Kernel::Sharp, h, clamp}, [&](const Vec3& d) {
      const double r2 = dot(d, d);
      clamped = clamped || r2 < clamp * clamp * h * h;
      return r2 <= h * h ? h * h / r2 - 1 : 0.0;
    });
    EXPECT_FALSE(clamped) << "a particle within the clamp radius of a face: pick another cluster";
  }
}

TEST(Transfer, MacStencilIsEachFieldsOwn) {
  // mac_stencil() computes two axis stencils per axis for the three face
  // fields (the normal one's and the tangential pair's); each field's must
  // be the one stencil8() gives on it alone, bit for bit, inside the
  // ghosted boxes, at their edges (the clamps) and beyond the domain, on
  // every rank count (the ranks' boxes end where their ghost layers do).
  Decomposition dec(geometry(), 3);
  const MacField u = dec.make_mac();
  const double dx = dec.geometry().dx;
  long long checked = 0, wrong = 0;
  for (int n = 0; n < 20000; ++n) {
    Vec3 x;
    for (int a = 0; a < 3; ++a) x[a] = -0.1 + 1.2 * (0.5 + 0.5 * std::sin(12.9898 * (n + 1) * (a + 1.3)));
    if (n % 7 == 0) x[n % 3] = std::floor(x[n % 3] / dx * 2) * dx / 2;  // exactly on faces and centres
    const grid::MacStencil m = grid::mac_stencil(u, x, 1 / dx);
    for (int a = 0; a < 3; ++a) {
      const grid::Stencil8 s = grid::stencil8(u[a].stagger(), u[a].ghosted(), x, 1 / dx);
      for (int c = 0; c < 3; ++c) {
        ++checked;
        wrong += s.base[c] != m.s[a].base[c] || s.w[c] != m.s[a].w[c];
      }
    }
  }
  EXPECT_EQ(wrong, 0) << "of " << checked;
}
