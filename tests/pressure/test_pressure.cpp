// Projection: a uniform inflow into a closed box full of liquid projects to
// zero with the linear pressure that balances it; with a free surface the
// divergence left in the liquid is at the solver tolerance.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <cmath>
#include <random>
#include <string>

#include "src/flip/liquid.hpp"
#include "src/pressure/pressure.hpp"
#include "src/sim/simulation.hpp"
#include "tests/common/namespaces.hpp"
#include "tests/common/test_scene.hpp"

namespace {
const std::string kBox = test::box_scene_text("box", 12, "[1.0, 1.0, 1.0]");  // 12^3 cells, all liquid
}  // namespace

// Each case runs with the default (liquid-only matrix) and with geometric
// multigrid (every owned cell a row, identity rows off the liquid, the null
// space as the liquid indicator), which must give the same projection.
class Pressure : public ::testing::TestWithParam<const char*> {
 protected:
  void SetUp() override {
    if (std::string(GetParam()) != "default") PetscOptionsSetValue(nullptr, "-pressure_pc_type", GetParam());
  }
  void TearDown() override {
    PetscOptionsClearValue(nullptr, "-pressure_pc_type");
    PetscOptionsClearValue(nullptr, "-pressure_pc_mg_levels");
    PetscOptionsClearValue(nullptr, "-pressure_pc_mg_galerkin");
  }
};
INSTANTIATE_TEST_SUITE_P(Preconditioners, Pressure, ::testing::Values("default", "mg", "mfmg", "bjacobi"));

TEST_P(Pressure, UniformInflowInClosedBoxProjectsToZero) {
  PetscOptionsSetValue(nullptr, "-pressure_ksp_rtol", "1e-12");
  const Scene s = test::scene_from_text(kBox);
  Decomposition dec(s.grid, 2);
  SolidGeometry solids(s.solids, s.grid, s.has("moving_solids"));
  FaceWeights w = compute_face_weights(solids, dec);
  PressureSolver solver(dec);
  Field phi = dec.make_field(Stagger::Cell, -0.5 * s.grid.dx);  // every cell liquid
  Field q = dec.make_field(Stagger::Cell, 0.0);
  MacField u = dec.make_mac(0.0);
  const Vec3 U{1.0, -0.5, 0.25};
  for (int a = 0; a < 3; ++a) u[a].fill(U[a]);
  const ProjectionStats st = solver.project(u, phi, w, q);
  EXPECT_TRUE(st.singular);
  EXPECT_EQ(st.unknowns, 12 * 12 * 12);
  double umax = 0, grad_err = 0;
  const double dx = s.grid.dx;
  for (int a = 0; a < 3; ++a)
    for_each(dec.owned(face_stagger(a)), [&](int i, int j, int k) {
      umax = std::max(umax, std::abs(u[a](i, j, k)));
      Index3 lo{i, j, k};
      lo[a] -= 1;
      if (lo[a] < 0 || i >= 12 || j >= 12 || k >= 12) return;
      // Interior face: (q_hi - q_lo)/dx = U_a (the gradient that cancels the inflow).
      grad_err = std::max(grad_err, std::abs((q(i, j, k) - q(lo[0], lo[1], lo[2])) / dx - U[a]));
    });
  // rtol 1e-12 on |b| ~ dx |U| sqrt(n): the velocity error is a few 1e-11.
  EXPECT_LT(dec.max(umax), 1e-9);
  EXPECT_LT(dec.max(grad_err), 1e-9);
  PetscOptionsClearValue(nullptr, "-pressure_ksp_rtol");
}

TEST_P(Pressure, FreeSurfaceDivergenceAtSolverTolerance) {
  const double rtol = 1e-10;
  PetscOptionsSetValue(nullptr, "-pressure_ksp_rtol", "1e-10");
  const Scene s = test::scene_from_text(kBox, {"solid.sphere=[{center=[0.5,0.3,0.5],radius=0.18}]"});
  Decomposition dec(s.grid, 2);
  SolidGeometry solids(s.solids, s.grid, s.has("moving_solids"));
  FaceWeights w = compute_face_weights(solids, dec);
  PressureSolver solver(dec);
  const double dx = s.grid.dx;
  Field phi = dec.make_field(Stagger::Cell, 0.0);
  for_each(phi.ghosted(), [&](int i, int j, int k) {
    (void)i;
    (void)k;
    phi(i, j, k) = j < 8 ? -0.5 * dx : (j == 8 ? 0.3 * dx : 1.5 * dx);  // liquid below y = 8 dx
  });
  Field q = dec.make_field(Stagger::Cell, 0.0);
  MacField u = dec.make_mac(0.0);
  for (int a = 0; a < 3; ++a)
    for_each(u[a].ghosted(), [&](int i, int j, int k) {
      u[a](i, j, k) = std::sin(1.3 * i + 2.1 * j * (a + 1)) + std::cos(0.7 * k - a);  // global, rank independent
    });
  const ProjectionStats st = solver.project(u, phi, w, q);
  EXPECT_FALSE(st.singular);
  EXPECT_GT(st.iterations, 0);
  Field div = dec.make_field(Stagger::Cell, 0.0);
  // Faces inside the sphere are closed; u there is the solid velocity (0).
  solver.divergence(u, phi, w, div);
  double dmax = 0;
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) { dmax = std::max(dmax, std::abs(div(i, j, k))); });
  // The residual |b - A q| <= rtol |b|, and b = -dx^2 div*: per cell the
  // divergence left is at most rtol |b| / dx^2; |b| <= dx^2 * 6 max|u|/dx * sqrt(n).
  const double bound = rtol * 6 * 2.0 / dx * std::sqrt(12.0 * 12 * 8);
  EXPECT_LT(dec.max(dmax), bound);
  PetscOptionsClearValue(nullptr, "-pressure_ksp_rtol");
}

namespace {
/// A tank of n^3 cells for the matrix-free multigrid: liquid below y = h
/// cells (0.6 n unless given), air above (the ghost-fluid surface at h
/// through theta), a solid cube of cells (closed faces, no role) in the
/// liquid, walls around the box. Returns the fine operator of -dx^2 div grad
/// as the pressure solver builds it, with the cells' liquid fractions.
FineOperator tank_operator(const Decomposition& dec, int n, double h = -1) {
  if (h < 0) h = 0.6 * n;  // surface height in cells
  // By value: `open` below keeps copies of these two, and the multigrid
  // calls it after this function has returned (by reference they read a
  // dead n: under the sanitizers' build every face read 0 and the coarse
  // levels came out empty).
  auto solid = [=](int i, int j, int k) {
    return i >= n / 4 && i < n / 2 && j >= n / 8 && j < n / 4 && k >= n / 4 && k < n / 2;
  };
  auto in = [=](int i, int j, int k) { return i >= 0 && i < n && j >= 0 && j < n && k >= 0 && k < n; };
  auto role = [&](int i, int j, int k) {
    if (solid(i, j, k)) return CellRole::None;
    return j + 0.5 < h ? CellRole::Unknown : CellRole::Air;
  };
  // Face (a, i, j, k): the low face of cell (i,j,k) along a; open between
  // two cells of the domain that are not solid.
  auto open = [=](int a, int i, int j, int k) {
    int lo[3] = {i, j, k};
    lo[a] -= 1;
    return in(i, j, k) && in(lo[0], lo[1], lo[2]) && !solid(i, j, k) && !solid(lo[0], lo[1], lo[2]) ? 1.0 : 0.0;
  };
  FineOperator f;
  f.diag = dec.make_field(Stagger::Cell, 0.0);
  for (Field& c : f.coupling) c = dec.make_field(Stagger::Cell, 0.0);
  f.role = dec.make_field<char>(Stagger::Cell, 0);
  for_each(dec.ghosted(Stagger::Cell), [&](int i, int j, int k) {
    if (role(i, j, k) != CellRole::Unknown) return;
    for (int a = 0; a < 3; ++a) {
      int lo[3] = {i, j, k};
      lo[a] -= 1;
      if (in(lo[0], lo[1], lo[2]) && role(lo[0], lo[1], lo[2]) == CellRole::Unknown)
        f.coupling[a](i, j, k) = open(a, i, j, k);
    }
  });
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) {
    f.role(i, j, k) = static_cast<char>(role(i, j, k));
    if (role(i, j, k) != CellRole::Unknown) return;
    double d = 0;
    for (int a = 0; a < 3; ++a)
      for (int s : {-1, 1}) {
        int nb[3] = {i, j, k};
        nb[a] += s;
        int face[3] = {i, j, k};
        if (s > 0) face[a] += 1;
        const double c = in(nb[0], nb[1], nb[2]) ? open(a, face[0], face[1], face[2]) : 0.0;
        // Ghost fluid: the air neighbour's centre lies (nb_y + 0.5 - h) cells above the surface.
        d += role(nb[0], nb[1], nb[2]) == CellRole::Air ? c / std::max(0.01, 1.0 - (nb[1] + 0.5 - h)) : c;
      }
    f.diag(i, j, k) = d;
  });
  f.open = [=](int a, int j, int k, int i0, int i1, double* out) {
    for (int i = i0; i < i1; ++i) out[i - i0] = open(a, i, j, k);
  };
  // As the pressure solver gives them: an unknown 1/2 + theta of its face to
  // air (at most 1), air 1/2 - its centre's height over the surface.
  f.fraction = dec.make_field<unsigned char>(Stagger::Cell, 0);
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) {
    const double v = j + 0.5 < h ? std::min(1.0, 0.5 + std::max(0.01, 1.0 - (j + 1.5 - h)))
                                 : std::clamp(0.5 - (j + 0.5 - h), 0.0, 1.0);
    f.fraction(i, j, k) = static_cast<unsigned char>(std::lround(v * kFractionScale));
  });
  return f;
}

/// Deterministic values of a global cell, the same on every rank count.
double pattern(int i, int j, int k, int seed) {
  return std::sin(1.7 * i + 0.3 * seed) * std::cos(2.3 * j - seed) + 0.5 * std::sin(0.9 * k + 3.1 * i * seed);
}
}  // namespace

TEST(Multigrid, VCycleIsASymmetricPositiveMap) {
  // CG needs a symmetric positive definite preconditioner: <B u, v> = <u, B
  // v> and <B u, u> > 0. The V-cycle is symmetric because the sweeps after
  // the coarse correction run the colours in the reverse order of those
  // before, the coarsest level's likewise, and P = 8 R^T. Round-off: each
  // entry of B u is a sum over a few hundred operations of values of order
  // |u|, so the two products agree to about 1e-13 of their size; 1e-10 is
  // far above that and far below what an asymmetric cycle gives (running
  // the post-sweeps in the pre-sweeps' order: about 1e-3). Twice: with
  // every level distributed (gather_cells 0), and with the levels below
  // 8^3 gathered onto every rank (the default), whose cycle there is the
  // replica's own.
  const int n = 16;
  GridGeometry g{{n, n, n}, 1.0 / n};
  Decomposition dec(g, 2);
  for (const int gather : {0, MultigridOptions{}.gather_cells}) {
    SCOPED_TRACE("gather_cells " + std::to_string(gather));
    MultigridOptions opt;
    opt.gather_cells = gather;
    Multigrid::CoarseGrids grids;
    Multigrid mg(dec, tank_operator(dec, n), grids, opt);
    EXPECT_GE(mg.levels(), gather == 0 || dec.size() == 1 ? 3 : 2);
    const long long rows = mg.rows();
    std::vector<double> u(rows), v(rows), bu(rows), bv(rows);
    long long r = 0;
    const Box3i own = dec.owned(Stagger::Cell);
    for_each(own, [&](int i, int j, int k) {
      if (j + 0.5 < 0.6 * n && !(i >= n / 4 && i < n / 2 && j >= n / 8 && j < n / 4 && k >= n / 4 && k < n / 2)) {
        u[r] = pattern(i, j, k, 1);
        v[r++] = pattern(i, j, k, 2);
      }
    });
    ASSERT_EQ(r, rows);
    mg.precondition(u.data(), bu.data());
    mg.precondition(v.data(), bv.data());
    double buv = 0, ubv = 0, buu = 0, scale = 0;
    for (long long i = 0; i < rows; ++i) {
      buv += bu[i] * v[i];
      ubv += u[i] * bv[i];
      buu += bu[i] * u[i];
      scale += std::abs(bu[i] * v[i]) + std::abs(u[i] * bv[i]);
    }
    buv = dec.sum(buv);
    ubv = dec.sum(ubv);
    buu = dec.sum(buu);
    scale = dec.sum(scale);
    std::printf("figure: <Bu,v> %.15g, <u,Bv> %.15g, relative difference %.2e\n", buv, ubv,
                std::abs(buv - ubv) / scale);
    EXPECT_LT(std::abs(buv - ubv), 1e-10 * scale);
    EXPECT_GT(buu, 0.0);
  }
}

TEST(Multigrid, VCycleContractsWhereverTheSurfaceCutsTheCoarseCells) {
  // The V-cycle alone as an iteration, e <- e - B A e, on the tank with its
  // surface moved through two fine cells in quarter steps, so that it cuts
  // the cells of every coarse level at different depths. A coarse free
  // surface that does not lie where the fine one is spoils the coarse
  // correction near it, and the rate then depends on the height. Here the
  // slowest mode is the solid cube's, 0.186 per cycle at every height
  // (red-black V(2,2) reaches about 0.1 on the Poisson problem in a box,
  // Trottenberg, Oosterlee & Schueller, Multigrid, 2001, ch. 2), so the
  // rate may vary by 10% over the heights (the rate measured over four
  // cycles scatters by under 1%) and stay under 0.25. Where a coarse cell
  // with an air child was air and its faces to air had theta 1, the rate
  // went from 0.186 to 0.52 as the surface rose through a coarse cell.
  const int n = 32;
  GridGeometry g{{n, n, n}, 1.0 / n};
  Decomposition dec(g, 2);
  double worst = 0, best = 1;
  for (int q = 0; q < 8; ++q) {
    const double h = 0.6 * n + 0.25 * q;
    Multigrid::CoarseGrids grids;
    Multigrid mg(dec, tank_operator(dec, n, h), grids);
    const long long rows = mg.rows();
    std::vector<double> e(rows), ae(rows), bae(rows);
    long long r = 0;
    for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) {
      if (j + 0.5 < h && !(i >= n / 4 && i < n / 2 && j >= n / 8 && j < n / 4 && k >= n / 4 && k < n / 2))
        e[r++] = pattern(i, j, k, 4);
    });
    ASSERT_EQ(r, rows);
    auto norm = [&] {
      double s = 0;
      for (double v : e) s += v * v;
      return std::sqrt(dec.sum(s));
    };
    // Four cycles first, so that the rate is the slowest mode's, then four
    // measured.
    double before = 0;
    for (int c = 0; c < 8; ++c) {
      if (c == 4) before = norm();
      mg.apply(e.data(), ae.data());
      mg.precondition(ae.data(), bae.data());
      for (long long m = 0; m < rows; ++m) e[m] -= bae[m];
    }
    const double factor = std::pow(norm() / before, 0.25);
    std::printf("figure: surface at %.2f cells: %.3f per V-cycle\n", h, factor);
    worst = std::max(worst, factor);
    best = std::min(best, factor);
  }
  EXPECT_LT(worst, 1.1 * best);
  EXPECT_LT(worst, 0.25);
}

TEST(Multigrid, IterationsStayFlatFromCoarseToFineGrids) {
  // The point of multigrid: CG's iterations to rtol 1e-8 barely grow with
  // the grid (McAdams et al. 2010 report about 10-15 for a free surface and
  // solids), where block-Jacobi ICC's double with each halving of dx. The
  // bound 1.5x from 16^3 to 64^3 is the project's target (docs/performance.md,
  // pressure preconditioners); a coarse level of the wrong scale (the mean
  // of the fine faces without the 1/4) or trilinear transfers replaced by
  // injection break it.
  PetscOptionsSetValue(nullptr, "-pressure_pc_type", "mfmg");
  PetscOptionsSetValue(nullptr, "-pressure_ksp_rtol", "1e-8");
  std::vector<int> its;
  for (const int n : {16, 32, 64}) {
    const Scene s = test::scene_from_text(test::box_scene_text("box", n, "[1.0, 1.0, 1.0]"),
                                          {"solid.sphere=[{center=[0.5,0.3,0.5],radius=0.18}]"});
    Decomposition dec(s.grid, 2);
    SolidGeometry solids(s.solids, s.grid, s.has("moving_solids"));
    FaceWeights w = compute_face_weights(solids, dec);
    PressureSolver solver(dec);
    const double dx = s.grid.dx;
    Field phi = dec.make_field(Stagger::Cell, 0.0), rhs = dec.make_field(Stagger::Cell, 0.0);
    Field psi = dec.make_field(Stagger::Cell, 0.0);
    for_each(phi.ghosted(), [&](int i, int j, int k) {
      phi(i, j, k) = (j + 0.5) * dx - 0.63;                           // surface at y = 0.63, between cell centres
      rhs(i, j, k) = pattern(i * 16 / n, j * 16 / n, k * 16 / n, 3);  // the same field at every n
    });
    const ProjectionStats st = solver.solve(rhs, phi, w, psi);
    std::printf("figure: %d^3: %d CG iterations with the matrix-free V-cycle, %lld unknowns\n", n, st.iterations,
                st.unknowns);
    its.push_back(st.iterations);
  }
  EXPECT_LE(its.back(), 1.5 * its.front());
  EXPECT_LE(its.back(), 20);
  PetscOptionsClearValue(nullptr, "-pressure_pc_type");
  PetscOptionsClearValue(nullptr, "-pressure_ksp_rtol");
}

TEST(FaceWeights, GridAlignedSolidSurfaceIsClosed) {
  // A solid box whose top lies on a grid face (y = 0.5 in a 16^3 box) and
  // whose side cuts the cells at x = 0.40625, half way through cell 6. The
  // face on the top surface separates the fluid from the solid: closed (0),
  // not open to a cell without a pressure unknown. Faces above it are open;
  // the y faces that the side halves are half open.
  const Scene s = test::scene_from_text(test::box_scene_text(
      "faces", 16, "[1.0, 0.25, 1.0]", "", "[[solid.box]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.40625, 0.5, 1.0]\n"));
  Decomposition dec(s.grid, 2);
  const SolidGeometry solids(s.solids, s.grid, s.has("moving_solids"));
  const FaceWeights w = compute_face_weights(solids, dec);
  const Box3i own = dec.owned(Stagger::FaceY);
  for (int k = own.lo[2]; k < own.hi[2]; ++k)
    for (int i = own.lo[0]; i < own.hi[0]; ++i)
      for (int j = own.lo[1]; j < own.hi[1]; ++j) {
        if (j == 0 || j == 16) continue;  // container walls
        // (The face at the top's edge, i = 6, j = 8, lies on the surface over
        // half its area; linear interpolation of the distance along its edges
        // cannot see that, so it is left out.)
        if (i == 6 && j == 8) continue;
        // (Likewise the faces of the first and last layers in z, whose corners
        // lie on the box's own z faces, in the container walls.)
        if (k == 0 || k == 15) continue;
        const float got = w(1, i, j, k);
        if (j <= 8 && i < 6) {
          EXPECT_EQ(got, 0.0f) << i << " " << j << " " << k;  // on or under the top: closed
        } else if (j < 8 && i == 6) {
          EXPECT_FLOAT_EQ(got, 0.5f) << i << " " << j << " " << k;  // halved by the side
        } else {
          EXPECT_EQ(got, 1.0f) << i << " " << j << " " << k;  // above or beside: open
        }
      }
  EXPECT_DOUBLE_EQ(fraction_inside(0, 0, 0, 0), 1.0);    // a face on the surface: solid
  EXPECT_DOUBLE_EQ(fraction_inside(0, 0, 1, 1), 0.0);    // touching along an edge: open
  EXPECT_DOUBLE_EQ(fraction_inside(-1, -1, 1, 1), 0.5);  // half
}

TEST(MovingSolidBoundary, SolidVelocityDrivesTheFlow) {
  // A closed tank full of liquid at rest around a solid sphere moving at V:
  // u . n = u_solid . n on the solid's faces must set the liquid in motion
  // (fluid displaced around the sphere) and leave no divergence, counting
  // the solid's flux through the closed part of each face, beyond the solver
  // tolerance; with the sphere at rest nothing moves.
  PetscOptionsSetValue(nullptr, "-pressure_ksp_rtol", "1e-12");
  const Vec3 V{0.4, 0.0, -0.2};
  const Scene s = test::scene_from_text(
      test::box_scene_text("moving", 16, "[1.0, 1.0, 1.0]", "effects = [\"moving_solids\"]",
                           "[[solid.sphere]]\ncenter = [0.5, 0.5, 0.5]\nradius = 0.2\nvelocity = [0.4, 0.0, -0.2]\n"));
  Decomposition dec(s.grid, 2);
  SolidGeometry solids(s.solids, s.grid, s.has("moving_solids"));
  const FaceWeights w = compute_face_weights(solids, dec);
  MacField us = dec.make_mac(0.0);
  const double dx = s.grid.dx;
  for (int a = 0; a < 3; ++a)
    for_each(us[a].ghosted(), [&](int i, int j, int k) {
      const Index3 idx{i, j, k};
      if (idx[a] <= 0 || idx[a] >= 16) return;  // walls at rest
      Vec3 x{(i + 0.5) * dx, (j + 0.5) * dx, (k + 0.5) * dx};
      x[a] -= 0.5 * dx;
      us[a](i, j, k) = solids.velocity(x)[a];
    });
  // Liquid everywhere but in the cells whose centre is inside the sphere
  // (they hold no particles in a simulation).
  Field phi = dec.make_field(Stagger::Cell, -0.5 * dx);
  for_each(phi.ghosted(), [&](int i, int j, int k) {
    if (solids.solid_distance({(i + 0.5) * dx, (j + 0.5) * dx, (k + 0.5) * dx}) < 0) phi(i, j, k) = 0.5 * dx;
  });
  for (const bool moving : {true, false}) {
    PressureSolver solver(dec);
    Field q = dec.make_field(Stagger::Cell, 0.0), div = dec.make_field(Stagger::Cell, 0.0);
    MacField u = dec.make_mac(0.0);
    solver.project(u, phi, w, q, moving ? &us : nullptr);
    solver.divergence(u, phi, w, div, moving ? &us : nullptr);
    double umax = 0, dmax = 0;
    for (int a = 0; a < 3; ++a)
      for_each(dec.owned(face_stagger(a)), [&](int i, int j, int k) {
        if (w(a, i, j, k) >= 1) umax = std::max(umax, std::abs(u[a](i, j, k)));  // open (fluid) faces
      });
    for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) { dmax = std::max(dmax, std::abs(div(i, j, k))); });
    umax = dec.max(umax);
    dmax = dec.max(dmax);
    // Divergence: rtol 1e-12 on |b| ~ dx |V| sqrt(n), over dx^2: below 1e-8.
    EXPECT_LT(dmax, 1e-8) << (moving ? "moving" : "at rest");
    if (moving)
      EXPECT_GT(umax, 0.1 * norm(V));  // the displaced liquid moves at a fair fraction of V
    else
      EXPECT_LT(umax, 1e-12);
  }
  PetscOptionsClearValue(nullptr, "-pressure_ksp_rtol");
}

TEST(Solids, KeyframesOfDifferentAxesTurnTheShortestWay) {
  // A bar 0.2 m long in x, keyframed from R(z, 90 deg) (lying along y) to
  // R(x, 90 deg) (along x) in 1 s. The rotation between them, R(x, 90)
  // R(z, -90), is 120 deg about (1, 1, -1)/sqrt(3) (unit quaternions
  // (1 + i)/sqrt2 (1 - k)/sqrt2 = (1 + i + j - k)/2, as ik = -j): the angular velocity is
  // constant, 2 pi/3 rad/s about that axis, and the bar ends along x.
  const Scene s =
      test::scene_from_text(test::box_scene_text("keys", 16, "[1.0, 0.25, 1.0]", "effects = [\"moving_solids\"]",
                                                 "[[solid.box]]\nmin = [0.4, 0.475, 0.475]\nmax = [0.6, 0.525, 0.525]\n"
                                                 "keyframes = [{time = 0.0, angle = 90.0, axis = [0.0, 0.0, 1.0]}, "
                                                 "{time = 1.0, angle = 90.0, axis = [1.0, 0.0, 0.0]}]\n"));
  SolidGeometry g(s.solids, s.grid, s.has("moving_solids"));
  const Vec3 c{0.5, 0.5, 0.5};
  const double r3 = 1 / std::sqrt(3.0), w = 2 * M_PI / 3;
  const Vec3 u{r3, r3, -r3};
  g.set_time(0.0);
  EXPECT_LT(g.solid_distance(c + Vec3{0, 0.09, 0}), 0);  // along y at the start
  EXPECT_GT(g.solid_distance(c + Vec3{0.09, 0, 0}), 0);
  for (double t : {0.25, 0.5, 0.75}) {
    g.set_time(t);
    // v = omega x (x - c): from two probes, omega (the pivot does not move).
    const double d = 0.01;
    const Vec3 vx = g.velocity(c + Vec3{d, 0, 0}), vy = g.velocity(c + Vec3{0, d, 0});
    // omega x e_x = (0, w_z, -w_y), omega x e_y = (-w_z, 0, w_x)
    const Vec3 om{vy.z / d, -vx.z / d, vx.y / d};
    EXPECT_NEAR(om.x, w * u.x, 1e-12) << "t " << t;
    EXPECT_NEAR(om.y, w * u.y, 1e-12) << "t " << t;
    EXPECT_NEAR(om.z, w * u.z, 1e-12) << "t " << t;
  }
  g.set_time(1.0);
  EXPECT_LT(g.solid_distance(c + Vec3{0.09, 0, 0}), 0);  // along x at the end
  EXPECT_GT(g.solid_distance(c + Vec3{0, 0.09, 0}), 0);
  EXPECT_GT(g.solid_distance(c + Vec3{0, 0, 0.09}), 0);
}

TEST(Solids, FaceWeightsNearTheSolidsOnlyAreThoseOfTheFullPass) {
  // compute_face_weights evaluates the solids' distance only at the nodes
  // of their bounding box and one node beyond. Against every face's fraction
  // from the distance at all four corners: equal bit for bit, for a turning
  // paddle (at four angles, a tip face on a grid plane at t = 0) and a
  // sphere, on every rank's ghosted faces. Leaving out the two lowest nodes of
  // that range on each axis fails it (556 faces differ).
  const Scene s = test::scene_from_text(
      test::box_scene_text("weights", 24, "[1.0, 0.25, 1.0]", "effects = [\"moving_solids\"]",
                           "[[solid.box]]\nmin = [0.2, 0.0, 0.475]\nmax = [0.8, 0.6, 0.525]\n"
                           "angular_velocity = [0.0, 6.283185307179586, 0.0]\npivot = [0.5, 0.3, 0.5]\n"
                           "[[solid.sphere]]\ncenter = [0.8, 0.7, 0.3]\nradius = 0.13\n"));
  Decomposition dec(s.grid, 2);
  SolidGeometry g(s.solids, s.grid, s.has("moving_solids"));
  const double dx = s.grid.dx;
  long long differ = 0, partial = 0;
  for (const double t : {0.0, 0.01, 0.13, 0.3}) {
    g.set_time(t);
    const FaceWeights w = compute_face_weights(g, dec);
    for (int a = 0; a < 3; ++a) {
      const int b = (a + 1) % 3, c = (a + 2) % 3;
      for_each(dec.ghosted(face_stagger(a)), [&](int i, int j, int k) {
        const Index3 f{i, j, k};
        if (f[a] == 0 || f[a] == s.grid.cells[a]) return;  // the container walls
        auto d = [&](int db, int dc) {
          Index3 n = f;
          n[b] += db;
          n[c] += dc;
          return g.solid_distance({n[0] * dx, n[1] * dx, n[2] * dx});
        };
        const double open = std::clamp(1.0 - fraction_inside(d(0, 0), d(1, 0), d(1, 1), d(0, 1)), 0.0, 1.0);
        differ += w(a, i, j, k) != static_cast<float>(open);
        partial += open > 0 && open < 1;
      });
    }
  }
  EXPECT_EQ(dec.sum(differ), 0);
  EXPECT_GT(dec.sum(partial), 1000);  // the cut faces are there to compare
}

TEST(Solids, RampStartsTheMotionSmoothly) {
  // ramp = T: the velocity is the smoothstep s(x) = 3 x^2 - 2 x^3 of
  // x = t / T times the full one (zero acceleration at 0 and T), and the
  // solid has moved the integral of it: T (x^3 - x^4 / 2), then t - T / 2.
  // A sphere at 1 m/s along x and a box turning at 2 rad/s, T = 0.2 s.
  const Scene s = test::scene_from_text(test::box_scene_text(
      "ramp", 16, "[1.0, 0.25, 1.0]", "effects = [\"moving_solids\"]",
      "[[solid.sphere]]\ncenter = [0.2, 0.6, 0.5]\nradius = 0.1\nvelocity = [1.0, 0.0, 0.0]\nramp = 0.2\n"
      "[[solid.box]]\nmin = [0.6, 0.45, 0.45]\nmax = [0.8, 0.55, 0.55]\nangular_velocity = [0.0, 2.0, 0.0]\n"
      "pivot = [0.7, 0.5, 0.5]\nramp = 0.2\n"));
  SolidGeometry g(s.solids, s.grid, s.has("moving_solids"));
  const double T = 0.2;
  const Vec3 pivot{0.7, 0.5, 0.5};
  for (const double t : {0.0, 0.05, 0.1, 0.15, 0.2, 0.3}) {
    g.set_time(t);
    const double x = std::min(t / T, 1.0), s_x = x * x * (3 - 2 * x);
    const double moved = t < T ? T * x * x * x * (1 - 0.5 * x) : t - 0.5 * T;
    EXPECT_NEAR(solids::ramp_factor(t, T), s_x, 1e-15) << "t " << t;
    EXPECT_NEAR(solids::ramp_distance(t, T), moved, 1e-15) << "t " << t;
    // The sphere: its centre where the integral says, moving at s(x) m/s.
    const Vec3 c{0.2 + moved, 0.6, 0.5};
    EXPECT_NEAR(g.solid_distance(c), -0.1, 1e-14) << "t " << t;
    EXPECT_NEAR(g.velocity(c + Vec3{0, 0.05, 0}).x, s_x, 1e-14) << "t " << t;
    // The box: turned by 2 moved rad, its surface point at the probe's
    // radius moving at 2 s(x) 0.05 m/s (omega x r, r along the turned x).
    const double a = 2 * moved;
    const Vec3 r{0.05 * std::cos(a), 0, -0.05 * std::sin(a)};
    const Vec3 v = g.velocity(pivot + r);
    EXPECT_NEAR(v.x, 2 * s_x * r.z, 1e-14) << "t " << t;
    EXPECT_NEAR(v.z, -2 * s_x * r.x, 1e-14) << "t " << t;
    // The box's long axis has turned by a: 0.09 m along it is inside.
    EXPECT_LT(g.solid_distance(pivot + 1.8 * r), 0) << "t " << t;
  }
  // The velocity is the derivative of the placement (central differences, O(h^2)).
  for (const double t : {0.03, 0.1, 0.17, 0.25}) {
    const double h = 1e-6;
    EXPECT_NEAR((solids::ramp_distance(t + h, T) - solids::ramp_distance(t - h, T)) / (2 * h),
                solids::ramp_factor(t, T), 1e-8)
        << "t " << t;
  }
}

TEST(Solids, KeyframedBoxFollowsItsPath) {
  // A 0.2 m cube keyframed from rest to 0.2 m along x and 90 degrees about y
  // in 1 s: halfway it is 0.1 m on and turned 45 degrees, moving at 0.2 m/s
  // and pi/2 rad/s; after the last keyframe it holds still.
  const Scene s = test::scene_from_text(
      test::box_scene_text("keys", 16, "[1.0, 0.25, 1.0]", "effects = [\"moving_solids\"]",
                           "[[solid.box]]\nmin = [0.4, 0.4, 0.4]\nmax = [0.6, 0.6, 0.6]\n"
                           "keyframes = [{time = 0.0}, {time = 1.0, offset = [0.2, 0.0, 0.0], angle = 90.0}]\n"));
  SolidGeometry g(s.solids, s.grid, s.has("moving_solids"));
  ASSERT_TRUE(g.moving());
  const double c45 = std::sqrt(0.5), w = M_PI / 2;
  g.set_time(0.5);
  const Vec3 centre{0.6, 0.5, 0.5};
  EXPECT_NEAR(g.solid_distance(centre), -0.1, 1e-14);
  // 0.01 beyond the face that the body's +x face has turned to (45 deg about y).
  EXPECT_NEAR(g.solid_distance(centre + 0.11 * Vec3{c45, 0, -c45}), 0.01, 1e-14);
  const Vec3 v = g.velocity(centre + Vec3{0, 0, 0.05});  // omega x r = (pi/2) y x 0.05 z
  EXPECT_NEAR(v.x, 0.2 + w * 0.05, 1e-14);
  EXPECT_NEAR(v.y, 0.0, 1e-14);
  EXPECT_NEAR(v.z, 0.0, 1e-14);
  EXPECT_NEAR(g.max_speed(), 0.2 + w * std::sqrt(3 * 0.01), 1e-14);  // corner 0.1 sqrt(3) from the pivot
  g.set_time(2.0);
  EXPECT_NEAR(g.solid_distance({0.7, 0.5, 0.5}), -0.1, 1e-14);
  EXPECT_NEAR(norm(g.velocity({0.7, 0.5, 0.55})), 0.0, 1e-14);
}

TEST(FreeSurface, StillTankHasTheHydrostaticPressure) {
  // A still tank 0.5 m deep on the seeded lattice (no jitter), one substep
  // from rest: the projection cancels gravity with q = p kick_dt / rho =
  // g kick_dt (h - y) at every liquid cell centre (kick_dt = dt / 2: the
  // first kick of leapfrog, docs/architecture.md). The ghost fluid represents a linear
  // pressure exactly when theta puts the surface where it is, so the error
  // is the solver's (rtol 1e-12 here). With the paper's r = d0 the air
  // cell's distance put the surface 0.17 dx high (theta 0.67 for 0.5): q
  // was g dt 0.17 dx too large everywhere. For 1 to 4 particles per axis.
  PetscOptionsSetValue(nullptr, "-pressure_ksp_rtol", "1e-12");
  for (const int n : {1, 2, 3, 4}) {
    const Scene s = test::scene_from_text(test::box_scene_text("tank", 16, "[1.0, 0.5, 1.0]", "effects = []"),
                                          {"flip.jitter=0", "flip.particles_per_cell=" + std::to_string(n)});
    Decomposition dec(s.grid, Registry::standard().halo(s));
    Simulation sim(s, dec);
    const double dt = 1e-3, g = 9.81, dx = 1.0 / 16, h = 0.5;
    sim.step(dt);
    const FluidState& st = sim.state();
    double worst = 0;
    for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) {
      if (st.phi(i, j, k) >= 0) return;
      const double y = (j + 0.5) * dx;
      worst = std::max(worst, std::abs(st.q(i, j, k) - g * st.kick_dt * (h - y)));
    });
    // rtol 1e-12 of |b| ~ g kick_dt dx^2 sqrt(cells): q within 1e-9 g kick_dt dx.
    EXPECT_GT(st.kick_dt, 0.0);
    EXPECT_LT(dec.max(worst), 1e-9 * g * st.kick_dt * dx) << n << " particles per axis";
  }
  PetscOptionsClearValue(nullptr, "-pressure_ksp_rtol");
}

namespace {
/// The surface height error the still tank's pressure sees, in units of dx:
/// one substep from rest, q = g kick_dt (h' - y) in the liquid cells for the
/// height h' that theta places; h' - h at the bottom cells (the largest
/// pressure, so the smallest relative solver error), the worst column.
double surface_height_error(int cells, int n, double top) {
  char block[64];
  std::snprintf(block, sizeof block, "[1.0, %.17g, 1.0]", top);
  const Scene s = test::scene_from_text(test::box_scene_text("tank", cells, block, "effects = []"),
                                        {"flip.jitter=0", "flip.particles_per_cell=" + std::to_string(n)});
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  const double dt = 1e-3, g = 9.81, dx = 1.0 / cells;
  sim.step(dt);
  const FluidState& st = sim.state();
  double err = 0;
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) {
    if (j != 0 || st.phi(i, j, k) >= 0) return;
    const double e = (st.q(i, j, k) / (g * st.kick_dt) + 0.5 * dx - top) / dx;
    if (std::abs(e) > std::abs(err)) err = e;
  });
  const double lo = dec.min(err), hi = dec.max(err);
  return std::abs(lo) > std::abs(hi) ? lo : hi;
}
}  // namespace

TEST(FreeSurface, SurfaceBetweenFacesConvergesAtFirstOrder) {
  // A still tank whose seeded surface lies between two faces, a quarter,
  // half and three quarters of a cell above one (4 particles per axis: the
  // top cell holds 1 to 3 of its 4 layers), and on the face (4 of 4); with
  // 2 per axis, half a cell above. The error is the same fraction of dx at
  // 16^3 and 32^3: first order in dx (the two tanks are the same in units
  // of dx, so this checks that the error depends on nothing else).
  // Bounds: a surface below the top cell's centre makes that cell air with
  // its averaged distance (liquid_distance's second pass); as liquid the
  // ghost fluid put the surface at its centre or above, (1/2 - q/4) dx +
  // 0.01 dx high (0.26 dx for q = 1). The averaged distance is the true one
  // to within 0.03 dx for 2 per axis over every height on a seeded lattice
  // (the kernel reaches two layers; docs/accuracy.md has the table); with 4
  // per axis, a kernel over three layers, it reads a surface at the centre
  // 0.07 dx low (measured -0.069), so 0.1 dx there. Above the centre the
  // air cell's distance places it (q = 3 read -0.24 dx when its only
  // fallback was the nearest particle).
  PetscOptionsSetValue(nullptr, "-pressure_ksp_rtol", "1e-12");
  for (const int q : {1, 2, 3, 4}) {
    const double e16 = surface_height_error(16, 4, 0.5 + q / 64.0), e32 = surface_height_error(32, 4, 0.5 + q / 128.0);
    std::printf("figure: surface %d/4 cell above a face: height error %+.4f dx at 16^3, %+.4f dx at 32^3\n", q, e16,
                e32);
    EXPECT_LT(std::abs(e16), 0.1) << q;
    // The same in units of dx: rtol 1e-12 leaves q within 1e-9 g dt dx.
    EXPECT_NEAR(e16, e32, 1e-6) << q;
  }
  const double half = surface_height_error(16, 2, 0.5 + 1 / 32.0);
  std::printf("figure: 2 per axis, surface half a cell above a face: height error %+.4f dx\n", half);
  EXPECT_LT(std::abs(half), 0.03);
  PetscOptionsClearValue(nullptr, "-pressure_ksp_rtol");
}

TEST(FreeSurface, AirPocketsInsideTheLiquidAreLiquid) {
  // A still tank 12 cells deep (24^3 cells, a lattice without jitter) with
  // particles taken out of: an L-shaped tunnel one cell high along the
  // floor, across the whole depth and half the width (it crosses every
  // rank's boundary on 2 and 4 ranks); one cell in the bulk; a 3x3x3
  // bubble; a chimney of 3 cells under the surface, open to the air above.
  // The tunnel and the cell are pockets (every cell beside the liquid, no
  // path to air farther from it): liquid, not Dirichlet points p = 0 inside
  // the liquid. The bubble's centre cell lies a cell from the liquid, so
  // the bubble is air the grid resolves and stays air, and so does the
  // chimney, which joins the air above. Without the pass the tunnel and the
  // cell are air (tried).
  const int n = 24;
  const Scene s =
      test::scene_from_text(test::box_scene_text("pockets", n, "[1.0, 0.5, 1.0]", "effects = []"), {"flip.jitter=0"});
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  FluidState& st = sim.state();
  const double dx = s.grid.dx;
  auto tunnel = [&](int i, int j, int k) { return j == 0 && ((i == 5) || (k == 12 && i >= 5 && i < 18)); };
  auto hole = [&](int i, int j, int k) { return i == 17 && j == 6 && k == 7; };
  auto bubble = [&](int i, int j, int k) { return i >= 8 && i <= 10 && j >= 5 && j <= 7 && k >= 16 && k <= 18; };
  auto chimney = [&](int i, int j, int k) { return i == 20 && j >= 9 && k == 20; };
  std::vector<char> keep(st.particles.size(), 1);
  for (size_t p = 0; p < keep.size(); ++p) {
    const Vec3& x = st.particles.position[p];
    const int i = floor_int(x[0] / dx), j = floor_int(x[1] / dx), k = floor_int(x[2] / dx);
    keep[p] = !(tunnel(i, j, k) || hole(i, j, k) || bubble(i, j, k) || chimney(i, j, k));
  }
  st.particles.compact(keep);
  const DistanceRadii radii = distance_radii(s.flip, s.constants.d0);
  const Particles halo = dec.gather_halo_particles(st.particles, std::max({dx, radii.R, radii.R_far}));
  liquid_distance(st.particles, halo, radii, dec, &st.weights, st.phi);
  long long wrong = 0, pockets = 0;
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) {
    const bool liquid = st.phi(i, j, k) < 0;
    if (tunnel(i, j, k) || hole(i, j, k)) {
      ++pockets;
      if (!liquid) ++wrong;
    } else if (bubble(i, j, k) || chimney(i, j, k)) {
      if (liquid) ++wrong;
    }
  });
  EXPECT_EQ(dec.sum(pockets), 24 + 12 + 1);  // the tunnel's two legs and the one cell
  EXPECT_EQ(dec.sum(wrong), 0);
}

TEST(FreeSurface, GhostDensityScalesTheHydrostaticPressure) {
  // Eq. 11's ghost density in the projection (ghost_mass.pressure): with
  // the transfer mass twice the stored mass at every particle, P2G's face
  // density rho_G / rho is 2 wherever a particle reaches, the operator is
  // div (1/2) grad and the update u -= (1/2) grad q, so the still tank's q
  // doubles: 2 g kick_dt (h - y). Dropping the density from the operator or from
  // the update breaks it (gravity is then not cancelled).
  PetscOptionsSetValue(nullptr, "-pressure_ksp_rtol", "1e-12");
  const Scene s =
      test::scene_from_text(test::box_scene_text("tank", 16, "[1.0, 0.5, 1.0]", "effects = []"), {"flip.jitter=0"});
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  FluidState& st = sim.state();
  st.transfer_mass = st.particles.add("double_mass", particles::Output::Hidden);
  for (size_t n = 0; n < st.particles.size(); ++n) st.particles[st.transfer_mass][n] = 2 * st.particles.mass[n];
  st.face_density = dec.make_mac(1.0);
  const double dt = 1e-3, g = 9.81, dx = 1.0 / 16, h = 0.5;
  sim.step(dt);
  double worst = 0, speed = 0;
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) {
    if (st.phi(i, j, k) >= 0) return;
    const double y = (j + 0.5) * dx;
    worst = std::max(worst, std::abs(st.q(i, j, k) - 2 * g * st.kick_dt * (h - y)));
  });
  for (const Vec3& v : st.particles.velocity) speed = std::max(speed, norm(v));
  // rtol 1e-12: q within 1e-9 g dt dx (twice the constant-density bound's q).
  EXPECT_LT(dec.max(worst), 2e-9 * g * st.kick_dt * dx);
  // Gravity cancelled: the particles stay at rest to the solver's tolerance.
  EXPECT_LT(dec.max(speed), 1e-9 * g * dt);
  PetscOptionsClearValue(nullptr, "-pressure_ksp_rtol");
}
