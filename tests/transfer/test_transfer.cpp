// P2G then G2P: a uniform velocity comes back exactly (both kernels), an affine
// one exactly in the interior with the trilinear kernel on a regular seed.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <cmath>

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
