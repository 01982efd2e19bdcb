// Whole-step invariants on a dam break with static solids, on any rank count:
// particle count and total mass constant, no particle inside a solid or
// outside the domain after any step, particles on the rank owning their cell.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <cmath>
#include <map>

#include "src/flip/stages.hpp"
#include "src/sim/simulation.hpp"
#include "tests/common/namespaces.hpp"
#include "tests/common/test_scene.hpp"

namespace {
const std::string kDamBreakWithSolids = test::box_scene_text("invariants", 16, "[0.3, 0.7, 1.0]", "", R"(
[time]
max_dt = 0.01
[[solid.box]]
min = [0.55, 0.0, 0.3]
max = [0.7, 0.25, 0.7]
[[solid.sphere]]
center = [0.8, 0.6, 0.5]
radius = 0.12
)");

void run_and_check(const Scene& s, int steps, double mass_rtol = 8 * 2.2e-16) {
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  const StepStats s0 = sim.stats();
  ASSERT_GT(s0.particles, 0);
  const Vec3 L = s.grid.size();
  for (int n = 0; n < steps; ++n) {
    sim.step(sim.stable_dt());
    const StepStats st = sim.stats();
    if (!s.has("thin_sheets")) {
      ASSERT_EQ(st.particles, s0.particles) << "step " << n;
    }
    // Masses never change; the sum differs only by summation order (Kahan
    // locally, one add per rank): a few ulps of the total.
    ASSERT_NEAR(st.total_mass, s0.total_mass, mass_rtol * s0.total_mass) << "step " << n;
    long long bad = 0, foreign = 0, nonfinite = 0;
    const Particles& p = sim.particles();
    for (size_t q = 0; q < p.size(); ++q) {
      const Vec3& x = p.position[q];
      bad +=
          sim.state().solids.distance(x) < 0 || x.x < 0 || x.y < 0 || x.z < 0 || x.x >= L.x || x.y >= L.y || x.z >= L.z;
      foreign += dec.owner_of_cell(dec.cell_of(x)) != dec.rank();
      nonfinite += !std::isfinite(p.velocity[q].x + p.velocity[q].y + p.velocity[q].z);
    }
    ASSERT_EQ(dec.sum(bad), 0) << "particles inside a solid or outside the domain after step " << n;
    ASSERT_EQ(dec.sum(foreign), 0) << "step " << n;
    ASSERT_EQ(dec.sum(nonfinite), 0) << "step " << n;
  }
  EXPECT_GT(sim.stats().kinetic_energy, 0);
}
}  // namespace

namespace {
/// P2G's extrapolation as it was: as many faces as the projection's.
class FullP2G : public stage::Stage {
 public:
  FullP2G(const Scene& s, const FluidState& st)
      : p2g_(sim::p2g_kernel(s), s.flip.sharp_radius, sim::extrapolation_layers(s, st)) {}
  std::string name() const override { return "test_full_p2g"; }
  std::string describe() const override { return "P2G again, every layer"; }
  void connect(FluidState& s) override { p2g_.connect(s); }
  void run(FluidState& s) override { p2g_.run(s); }

 private:
  flip::ToGridStage p2g_;
};

/// Runs s to t_end with the pipeline's P2G and with P2G redone right after
/// it extrapolating every layer; the number of particles whose position or
/// velocity differ at all.
long long differ_from_full_p2g_extrapolation(const Scene& s, double t_end) {
  Decomposition dec(s.grid, Registry::standard().halo(s));
  sim::Entry full;
  full.spec.name = "test_full_p2g";
  full.make = [](const Scene& sc, FluidState& st) { return std::make_unique<FullP2G>(sc, st); };
  Simulation capped(s, dec), all(s, dec, Registry::standard().with(full, "p2g"));
  while (capped.time() < t_end) {
    const double dt = capped.stable_dt();
    capped.step(dt);
    all.step(dt);
  }
  const Particles &a = capped.particles(), &b = all.particles();
  if (a.size() != b.size()) return dec.sum(static_cast<long long>(a.size()));
  long long differ = 0;
  for (size_t n = 0; n < a.size(); ++n)
    for (int c = 0; c < 3; ++c) differ += a.position[n][c] != b.position[n][c] || a.velocity[n][c] != b.velocity[n][c];
  return dec.sum(differ);
}
}  // namespace

TEST(Invariants, TwoFacesOfP2GExtrapolationRunAsAllOfThem) {
  // ToGridStage::p2g_layers: with the trilinear kernel P2G extrapolates
  // two faces, not the projection's cfl + 2, because nothing reads the
  // others before the projection replaces them. Bit for bit the same
  // particles, then: static solids (cells centred in them are liquid), a
  // moving paddle, and the dam break at cfl 3 (5 faces) through its
  // impact, where air pockets close.
  EXPECT_EQ(differ_from_full_p2g_extrapolation(test::scene_from_text(kDamBreakWithSolids), 0.3), 0);
  const Scene paddle =
      test::scene_from_text(test::box_scene_text("paddle", 32, "[1.0, 0.2, 1.0]", "effects = [\"moving_solids\"]",
                                                 "[[solid.box]]\nmin = [0.2, 0.0, 0.45]\nmax = [0.8, 0.6, 0.55]\n"
                                                 "angular_velocity = [0.0, 6.0, 0.0]\npivot = [0.5, 0.3, 0.5]\n"));
  EXPECT_EQ(differ_from_full_p2g_extrapolation(paddle, 0.15), 0);
  const Scene cfl3 = test::scene_from_text(test::box_scene_text("cfl3", 32, "[0.25, 0.5, 1.0]", "effects = []"),
                                           {"time.cfl=3", "time.max_dt=1"});
  EXPECT_EQ(differ_from_full_p2g_extrapolation(cfl3, 0.5), 0);
}

TEST(Invariants, DamBreakWithSolidsTrilinear) {
  const Scene s = test::scene_from_text(kDamBreakWithSolids);
  run_and_check(s, 60);
}

TEST(Invariants, DamBreakWithSolidsSharpKernel) {
  const Scene s = test::scene_from_text(kDamBreakWithSolids, {"flip.kernel=sharp"});
  run_and_check(s, 30);
}

TEST(Invariants, DamBreakWithThinSheets) {
  // Insertions move mass by products of 1/3 and 2/3 and removals give it back:
  // the total changes by round-off only, a few ulps per moved mass per step
  // (1e-13 relative bounds 60 steps of that).
  const Scene s = test::scene_from_text(kDamBreakWithSolids, {"effects=[\"thin_sheets\"]"});
  run_and_check(s, 60, 1e-13);
}

namespace {
/// x in the frame of a box turning at w about pivot, at time t (as SolidGeometry).
Vec3 body_frame(const Vec3& x, const Vec3& pivot, const Vec3& w, double t) {
  const double wn = norm(w), angle = -wn * t;
  const Vec3 k = (1.0 / wn) * w, v = x - pivot;
  const double c = std::cos(angle), s = std::sin(angle);
  return pivot + c * v + s * cross(k, v) + (1 - c) * dot(k, v) * k;
}
}  // namespace

namespace {
/// A paddle `thick` cells thick (n^3 cells) turning at two revolutions per
/// second about the vertical axis in a 0.3 m pool: tip speed 3.8 m/s, for
/// half a revolution. After every substep no particle may be inside it,
/// and no particle that was beside its blade (away from the tips and the
/// top) may have changed sides of it: nothing tunnels through the moving
/// wall. The blade's largest move in a substep, and its thickness as the
/// scene's text writes it (6 decimals), in cells.
struct PaddleRun {
  double move, thickness;
  double subcycled;  ///< particle-substeps that sub-cycled on their own (time.substep_cfl)
};
PaddleRun paddle_run(int n, int thick, const std::vector<std::string>& overrides) {
  const double dx = 1.0 / n, w = 4 * M_PI, half = 0.5 * thick * dx;
  const Vec3 pivot{0.5, 0.3, 0.5}, omega{0, w, 0};
  const Scene s = test::scene_from_text(
      test::box_scene_text("paddle", n, "[1.0, 0.3, 1.0]", "effects = [\"moving_solids\"]",
                           "[[solid.box]]\nmin = [0.2, 0.0, " + std::to_string(0.5 - half) + "]\nmax = [0.8, 0.6, " +
                               std::to_string(0.5 + half) + "]\nangular_velocity = [0.0, " + std::to_string(w) +
                               ", 0.0]\npivot = [0.5, 0.3, 0.5]\n"),
      overrides);
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  SolidGeometry paddle(s.solids, s.grid, s.has("moving_solids"));
  // Its fastest points are the tip's edges, 0.3 m out and half the
  // thickness off the axis (w and the faces as the scene's text writes
  // them: 6 decimals); the corners 0.3 m above and below the pivot move no
  // faster.
  auto written = [](double v) { return std::stod(std::to_string(v)); };
  EXPECT_NEAR(paddle.max_speed(), written(w) * std::hypot(0.3, 0.5 - written(0.5 - half)), 1e-12);
  auto side = [&](const Vec3& x, double t) {  // -1/+1 beside the blade, 0 elsewhere
    const Vec3 b = body_frame(x, pivot, omega, t);
    const bool blade = std::abs(b.x - 0.5) < 0.3 - 2 * dx && b.y < 0.55 && std::abs(b.z - 0.5) < half + 2 * dx;
    return blade ? (b.z > 0.5 ? 1 : -1) : 0;
  };
  long long inside = 0, crossed = 0, checked = 0;
  double worst_move = 0, subcycled = 0;
  while (sim.time() < 0.25) {
    const Particles& p = sim.particles();
    std::map<std::int64_t, int> before;
    for (size_t i = 0; i < p.size(); ++i)
      if (const int sd = side(p.position[i], sim.time()); sd != 0) before[p.id[i]] = sd;
    const double dt = sim.stable_dt();
    worst_move = std::max(worst_move, paddle.max_speed() * dt / dx);
    sim.step(dt);
    subcycled += sim.find<AdvectionStage>()->values(sim.state())[3];
    paddle.set_time(sim.time());
    for (size_t i = 0; i < p.size(); ++i) {
      inside += paddle.solid_distance(p.position[i]) <= 0;
      const int sd = side(p.position[i], sim.time());
      const auto it = before.find(p.id[i]);
      if (sd == 0 || it == before.end()) continue;
      ++checked;
      crossed += sd != it->second;
    }
  }
  EXPECT_EQ(dec.sum(inside), 0);
  EXPECT_EQ(dec.sum(crossed), 0);
  EXPECT_GT(dec.sum(checked), 10000);  // many particles beside the blade, every substep
  return {worst_move, (written(0.5 + half) - written(0.5 - half)) / dx, subcycled};
}
}  // namespace

TEST(MovingSolids, ThinFastPaddleLeaksNothing) {
  // Two cells thick at 24^3, cfl 3 and no max_dt: the blade's fastest point
  // moves at most one cell per substep (a particle it passes over is then
  // within it; the text's faces make it 1 + 8e-6 cells), to round-off of
  // dt = cells dx / speed.
  const PaddleRun r = paddle_run(24, 2, {"time.cfl=3", "time.max_dt=1"});
  EXPECT_NEAR(r.thickness, 2, 1e-4);
  EXPECT_NEAR(r.move, std::max(1.0, r.thickness / 2), 1e-12);
}

TEST(MovingSolids, ThickFastPaddleMovesHalfItsThicknessAndLeaksNothing) {
  // Eight cells thick at 32^3, cfl 3 and no max_dt: the blade may move
  // min(cfl, 8 / 2) = 3 cells per substep (its bound, reached while the
  // liquid is slower than it: dt = 3 dx / speed); with one cell, as the
  // thin blade's, it would take three times the substeps. Nothing tunnels.
  const PaddleRun r = paddle_run(32, 8, {"time.cfl=3", "time.max_dt=1"});
  EXPECT_NEAR(r.thickness, 8, 1e-4);
  EXPECT_NEAR(r.move, 3.0, 1e-12);
}

TEST(MovingSolids, ThickFastPaddleLeaksNothingWithItsFastParticlesSubcycled) {
  // The same blade at cfl 1.5 with time.substep_cfl 3: the substep is cfl
  // 3's, the blade still moves min(cfl, 8 / 2) = 1.5 cells per substep, and
  // the particles it flings faster than 1.5 cells per substep take their
  // own 2, 4 ... steps, the blade moving with each (AdvectionStage). None
  // ends inside it, none crosses it.
  const PaddleRun r = paddle_run(32, 8, {"time.cfl=1.5", "time.substep_cfl=3", "time.max_dt=1"});
  EXPECT_NEAR(r.move, 1.5, 1e-12);
  EXPECT_GT(r.subcycled, 100);  // measured 355 to 0.25 s: the check met sub-cycled particles
}

TEST(MovingSolids, PaddleStartingFromRestThrowsNoJets) {
  // The paper-size stirring box's geometry at 45^3: a pool 3 cells deep, a
  // paddle whose tip faces (x = 0.2, 0.8) lie on grid planes, spun up from
  // rest over 0.25 s (ramp). The liquid moves at about the paddle's speed
  // where the paddle pushes it and a little faster round its edges: the
  // fastest particle at 1.4-2.1x the blade's fastest point over the first
  // 0.03 s (45^3 and 60^3). Three times that speed is the bound. Where a
  // cell inside the blade was liquid for the pressure (the extension into
  // solids) its faces to air, partly open where the tilting tip uncovers a
  // sliver, carried q / (theta dx) into the particles beside them: 10-40x
  // the blade's speed (0.35-0.75 m/s against 0.01-0.08 m/s), 18 m/s at the
  // paper's 180^3 without the ramp.
  const Scene s =
      test::scene_from_text(test::box_scene_text("paddle", 45, "[1.0, 0.067, 1.0]", "effects = [\"moving_solids\"]", R"(
[time]
max_dt = 0.006
[flip]
flip_ratio = 0.95
particles_per_cell = 2
jitter = 0.1
[[solid.box]]
min = [0.2, 0.0, 0.475]
max = [0.8, 0.6, 0.525]
angular_velocity = [0.0, 6.283185307179586, 0.0]
pivot = [0.5, 0.3, 0.5]
ramp = 0.25
)"));
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  const double tip = 2 * M_PI * 0.3;  // m/s at full speed: the blade's corners 0.3 m from the axis
  double worst = 0;
  int checked = 0;
  while (sim.time() < 0.03) {
    sim.step(sim.stable_dt());
    if (sim.time() < 0.005) continue;  // below 0.5 mm/s everything is round-off
    const double blade = tip * solids::ramp_factor(sim.time(), 0.25);
    worst = std::max(worst, sim.stats().max_speed / blade);
    ++checked;
  }
  EXPECT_GE(checked, 4);
  EXPECT_LT(worst, 3.0) << "fastest particle / fastest point of the blade";
}

TEST(StaticSolids, FilmOnAVerticalFaceFallsFreely) {
  // A film one cell thick standing against the vertical face of a static
  // box (32^3, free-slip walls), air everywhere else, falls for 0.1 s: in
  // the inviscid model nothing holds it, so every particle's velocity is
  // -g t. Only round-off separates the film's cells from free fall (the
  // uniform fall is divergence free and the air pressure is zero), so 1%
  // is a margin over the interpolation, not a tolerance the physics needs.
  // Earlier builds held the faces inside the box at rest, which every
  // particle within half a cell of the face sampled: the film hung there
  // at a fraction of that speed. Leapfrog's velocities are half a substep
  // behind the positions: -g (t - dt / 2), dt the last substep.
  const double dx = 1.0 / 32;
  const Scene s = test::scene_from_text(test::box_scene_text(
      "film", 32, "[0.1, 0.1, 0.1]", "effects = []",  // the helper's block lies inside the box: no particles
      "[[fluid.block]]\nmin = [0.5, 0.4, 0.25]\nmax = [" + std::to_string(0.5 + dx) +
          ", 0.8, 0.75]\n[[solid.box]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.5, 1.0, 1.0]\n"));
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  ASSERT_GT(sim.stats().particles, 1000);
  while (sim.time() < 0.1 - 1e-12) sim.step(std::min(sim.stable_dt(), 0.1 - sim.time()));
  const Particles& p = sim.particles();
  const double expected = -9.81 * (sim.time() - 0.5 * sim.state().dt);
  double sum = 0, slowest = -1e300;  // a rank may hold none
  for (size_t i = 0; i < p.size(); ++i) {
    sum += p.velocity[i].y;
    slowest = std::max(slowest, p.velocity[i].y);
  }
  const double mean = dec.sum(sum) / static_cast<double>(dec.sum(static_cast<long long>(p.size())));
  EXPECT_NEAR(mean, expected, 0.01 * std::abs(expected));
  EXPECT_LT(dec.max(slowest), 0.99 * expected);  // no particle held back
}

/// The mean and the slowest vertical velocity of the particles in the upper
/// half of the box after 0.1 s of a 32^3 scene with a one-cell film along the
/// ceiling's edge at x = 0 and one cell of liquid against the ceiling's
/// middle; and the free fall the leapfrog velocities follow, -g (t - dt / 2).
struct CeilingFall {
  double mean, slowest, expected;
};
CeilingFall ceiling_fall(const std::vector<std::string>& overrides) {
  const Scene s = test::scene_from_text(test::box_scene_text("ceiling", 32, "[0.1, 0.1, 0.1]", "effects = []",
                                                             "[[fluid.block]]\nmin = [0.0, 0.96875, 0.25]\n"
                                                             "max = [0.03125, 1.0, 0.75]\n"
                                                             "[[fluid.block]]\nmin = [0.5, 0.96875, 0.5]\n"
                                                             "max = [0.53125, 1.0, 0.53125]\n"),
                                        overrides);
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  while (sim.time() < 0.1 - 1e-12) sim.step(std::min(sim.stable_dt(), 0.1 - sim.time()));
  const Particles& p = sim.particles();
  double sum = 0, slowest = -1e300;  // a rank may hold none
  long long n = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    if (p.position[i].y < 0.5) continue;  // the helper's block on the floor
    sum += p.velocity[i].y;
    slowest = std::max(slowest, p.velocity[i].y);
    ++n;
  }
  EXPECT_EQ(dec.sum(n), 8 * (16 + 1));  // 16 cells of film and one cell, 8 particles each, all still above
  return {dec.sum(sum) / static_cast<double>(dec.sum(n)), dec.max(slowest),
          -9.81 * (sim.time() - 0.5 * sim.state().dt)};
}

TEST(ContainerWalls, FilmAndDropOnTheCeilingFallFreely) {
  // Nothing holds liquid against a ceiling in the inviscid model without
  // surface tension: with separating walls (the default) both fall at g
  // from the first substep. Each of their cells has air below, and its
  // ceiling face is let go (pressure::SeparatingWalls): the fall is
  // uniform, so divergence free, and the pressure stays zero; only
  // round-off separates the particles from free fall (measured: every one
  // at -0.952147 against -0.952147 m/s, on 1 and 2 ranks), so 1% is a margin,
  // as in FilmOnAVerticalFaceFallsFreely. Held, the cell's incompressibility
  // against the ceiling kept them there: mean -0.20 m/s, the slowest -0.02
  // (the single particles that hung in the ceiling's edges of the 64^3 dam
  // break for seconds, docs/volume.md).
  const CeilingFall f = ceiling_fall({});
  EXPECT_NEAR(f.mean, f.expected, 0.01 * std::abs(f.expected));
  EXPECT_LT(f.slowest, 0.99 * f.expected);  // no particle held back
  // The same scene with every wall holding u . n = 0: the measure sees the
  // difference (mean above half of free fall).
  const CeilingFall held = ceiling_fall({"physics.separating_walls=false"});
  EXPECT_GT(held.mean, 0.5 * held.expected);
}

TEST(StaticSolids, StillTankAroundASphereStaysStill) {
  // Still water 0.5 m deep over a sphere standing on nothing in it (24^3,
  // seeded lattice, no jitter), 0.4 s: the cells the sphere cuts have their
  // centres inside it and hold no particle; counted as air they put a free
  // surface inside the liquid, and the tank reached 9 m/s and 41 J by 0.4 s.
  // Bound: 1e-3 sqrt(g h), spurious currents below a thousandth of the
  // shallow-water wave speed (measured 9.7e-4 m/s at 0.2 s, 0.44 of it).
  const Scene s = test::scene_from_text(
      test::box_scene_text("sphere_tank", 24, "[1.0, 0.5, 1.0]", "effects = []",
                           "[flip]\njitter = 0.0\n[[solid.sphere]]\ncenter = [0.5, 0.2, 0.5]\nradius = 0.15\n"));
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  double worst = 0;
  while (sim.time() < 0.4 - 1e-12) {
    sim.step(std::min(sim.stable_dt(), 0.4 - sim.time()));
    worst = std::max(worst, sim.stats().max_speed);
  }
  EXPECT_LT(worst, 1e-3 * std::sqrt(9.81 * 0.5));
}

namespace {
/// Mean drop of a block of liquid falling freely through an open box (16^3,
/// no wall reached) over the given substeps, with time.scheme = scheme.
double free_fall_drop(const std::string& scheme, const std::vector<double>& dts) {
  const Scene s = test::scene_from_text(
      "name = \"free_fall\"\neffects = []\n[domain]\nsize = [1.0, 1.0, 1.0]\ncells = [16, 16, 16]\n"
      "[time]\nscheme = \"" +
      scheme +
      "\"\n[flip]\njitter = 0.0\n[[fluid.block]]\nmin = [0.375, 0.625, 0.375]\nmax = [0.625, 0.875, 0.625]\n"
      "[output]\nframes = false\n");
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  auto mean_y = [&] {
    const Particles& p = sim.particles();
    double sum = 0;
    for (size_t i = 0; i < p.size(); ++i) sum += p.position[i].y;
    return dec.sum(sum) / static_cast<double>(dec.sum(static_cast<long long>(p.size())));
  };
  const double y0 = mean_y();
  for (const double dt : dts) sim.step(dt);
  return mean_y() - y0;
}
}  // namespace

TEST(TimeIntegration, FreeFallIsExactWithLeapfrog) {
  // A block falling freely (no wall, air all round): every face it covers
  // holds the same velocity, divergence free, so the pressure is zero and
  // only gravity acts. Leapfrog (kicks over the mean of adjacent substeps,
  // half a substep first) lands on g t^2 / 2 for any sequence of substeps;
  // symplectic Euler on g sum(dt_n t_(n+1)), g t (t + dt) / 2 for equal
  // substeps: ahead by g t dt / 2 = 4.9 mm at dt = 0.01 s, t = 0.1 s.
  // 1e-6 m is round-off and the pressure solver's residual, under a
  // thousandth of that lead.
  const double g = 9.81;
  const std::vector<double> equal(10, 0.01), varying{0.004, 0.012, 0.02, 0.008, 0.016, 0.01, 0.014, 0.006, 0.01};
  EXPECT_NEAR(free_fall_drop("leapfrog", equal), -0.5 * g * 0.1 * 0.1, 1e-6);
  EXPECT_NEAR(free_fall_drop("leapfrog", varying), -0.5 * g * 0.1 * 0.1, 1e-6);
  EXPECT_NEAR(free_fall_drop("symplectic_euler", equal), -0.5 * g * 0.1 * 0.11, 1e-6);
}
