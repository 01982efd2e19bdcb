// The substep: its CFL bound (Simulation::stable_dt), results that do not
// depend on how many substeps a frame takes (G2P's blend per unit time), and
// an advection that keeps its CFL when the grid is faster than the particles.
#include <gtest/gtest.h>

#include <cmath>

#include "src/flip/stages.hpp"
#include "src/sim/simulation.hpp"
#include "tests/common/namespaces.hpp"
#include "tests/common/test_scene.hpp"

namespace {
/// A 16^3 dam break (block 0.25 x 0.5 x 1 m), plain FLIP.
Scene dam_break(const std::vector<std::string>& overrides) {
  return test::scene_from_text(test::box_scene_text("dt", 16, "[0.25, 0.5, 1.0]", "effects = []"), overrides);
}

/// Kinetic energy at t_end, stepping by stable_dt (the last step cut to end there).
double kinetic_energy_at(const Scene& s, double t_end, long long* substeps = nullptr) {
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  long long n = 0;
  while (sim.time() < t_end - 1e-12) {
    sim.step(std::min(sim.stable_dt(), t_end - sim.time()));
    ++n;
  }
  if (substeps) *substeps = n;
  return sim.stats().kinetic_energy;
}
}  // namespace

TEST(TimeStep, BoundCoversWhatGravityAddsAndNotMore) {
  // At rest the bound is the fall of cfl cells from rest, g dt^2 = cfl dx
  // (v = 0 in (v + g dt) dt = cfl dx), whatever max_dt above it: earlier
  // builds added g max_dt to the speed, so max_dt = 1000 gave a substep of
  // 6e-6 s. Round-off of the closed form only.
  for (const double max_dt : {1.0, 1000.0}) {
    const Scene s = dam_break({"time.max_dt=" + std::to_string(max_dt), "time.cfl=1"});
    Decomposition dec(s.grid, Registry::standard().halo(s));
    Simulation sim(s, dec);
    const double dx = 1.0 / 16, g = 9.81, dt = sim.stable_dt();
    EXPECT_NEAR(dt, std::sqrt(dx / g), 1e-14) << "max_dt " << max_dt;
    // After some steps the particles move: the bound's root still solves
    // (vmax + g dt) dt = cfl dx.
    for (int n = 0; n < 5; ++n) sim.step(sim.stable_dt());
    const double v = sim.stats().max_speed, d = sim.stable_dt();
    EXPECT_NEAR((v + g * d) * d, dx, 1e-13 * dx) << "max_dt " << max_dt;
  }
  // A small max_dt still caps it.
  const Scene s = dam_break({"time.max_dt=0.001"});
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  EXPECT_EQ(sim.stable_dt(), 0.001);
}

TEST(TimeStep, KineticEnergyDoesNotDependOnTheCfl) {
  // The case: the dam break at t = 1/30 s, flip_ratio 0.95, at cfl 1
  // (6 substeps) and 0.001 (about 130). Measured: 4.300 J and 4.247 J
  // (-1.2%); pure FLIP at the same CFLs differs by 0.4% (the time
  // integration's own O(dt) error), and the PIC share per transfer still
  // averages a little more with more transfers: 3% covers both. With the
  // ratio applied per substep, as earlier builds did, cfl 0.001 gave 3.53 J
  // (-18%). Symplectic Euler, whose velocities are those at t: leapfrog's
  // lie half a substep behind, so at cfl 1 its kinetic energy is the
  // liquid's at t - dt / 2 (9% less this early: the scheme's matter, test
  // FreeFallIsExactWithLeapfrog), not the blend's.
  const double t = 1.0 / 30;
  long long n1 = 0, n2 = 0;
  const std::string euler = "time.scheme=\"symplectic_euler\"";
  const double coarse = kinetic_energy_at(dam_break({"time.cfl=1", euler}), t, &n1);
  const double fine = kinetic_energy_at(dam_break({"time.cfl=0.001", euler}), t, &n2);
  EXPECT_GT(n2, 10 * n1);  // the two runs do differ in their substeps
  EXPECT_NEAR(fine / coarse, 1.0, 0.03);
}

TEST(TimeStep, SubstepRatioIsPerUnitTime) {
  // flip^(dt / ratio_time): two substeps of dt keep what one of 2 dt keeps,
  // to round-off of pow; 1 stays pure FLIP and 0 pure PIC.
  const flip::ToParticlesStage g2p(0.95, 0.006);
  EXPECT_NEAR(g2p.substep_ratio(0.006), 0.95, 1e-15);
  EXPECT_NEAR(g2p.substep_ratio(0.001) * g2p.substep_ratio(0.001), g2p.substep_ratio(0.002), 1e-15);
  EXPECT_EQ(flip::ToParticlesStage(1.0, 0.006).substep_ratio(0.1), 1.0);
  EXPECT_EQ(flip::ToParticlesStage(0.0, 0.006).substep_ratio(0.001), 0.0);
}

TEST(TimeStep, AdvectionKeepsItsCflWhenTheGridIsFaster) {
  // cfl 5 through max_dt 1 (the bound allows up to 5 cells per substep):
  // the 32^3 dam break runs to its impact on the far wall, where the
  // projected grid is faster than the particles were, without a particle
  // leaving the ghost cells (that would throw core::Unstable), and the
  // energy stays within the run's potential energy release.
  const Scene s = test::scene_from_text(test::box_scene_text("cfl5", 32, "[0.25, 0.5, 1.0]", "effects = []"),
                                        {"time.cfl=5", "time.max_dt=1"});
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  EXPECT_GE(dec.halo(), flip::AdvectionStage::halo_cells(5.0));
  double grid_cfl = 0, subcycles = 0;
  while (sim.time() < 0.5) {
    sim.step(sim.stable_dt());
    const std::vector<double> v = sim.find<flip::AdvectionStage>()->values(sim.state());
    grid_cfl = std::max(grid_cfl, v[0]);
    subcycles += v[1];
  }
  // The grid did outrun the particles' bound (measured 5.6 cells per
  // substep), and the advection split those substeps.
  EXPECT_GT(grid_cfl, 5.0);
  EXPECT_GT(subcycles, 0);
  // Potential energy released at most: the block's centre of mass falls
  // from 0.25 m to the floor at most, 125 kg * 9.81 * 0.25 = 307 J.
  EXPECT_LT(sim.stats().kinetic_energy, 307.0);
  EXPECT_GT(sim.stats().kinetic_energy, 10.0);
}

TEST(TimeStep, AParticleOutrunningTheGhostCellsIsAnErrorOnEveryRank) {
  // A grid moving 20 cells in one substep along an axis the ranks split (x
  // on one rank): on one rank the walls
  // hold the particles (no neighbour's cells to outrun); on more, particles
  // near a rank boundary would sample beyond the ghost cells, which the
  // stage reports on every rank instead of clamping the samples silently.
  const Scene s = dam_break({});
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  FluidState& st = sim.state();
  st.dt = 0.01;
  const double dx = 1.0 / 16;
  int axis = 0;
  bool split = false;
  for (int a = 2; a >= 0; --a) {
    const Box3i own = dec.owned(Stagger::Cell);
    if (dec.max(static_cast<long long>(own.lo[a] > 0 || own.hi[a] < 16)) > 0) {
      axis = a;
      split = true;
    }
  }
  for (int a = 0; a < 3; ++a) st.u[a].fill(a == axis ? 20 * dx / st.dt : 0.0);
  flip::AdvectionStage advection(s.time.cfl, s.time.substep_bound());
  bool threw = false;
  try {
    advection.run(st);
  } catch (const core::Unstable&) {
    threw = true;
  }
  EXPECT_EQ(threw, split);
}

namespace {
/// A stage that does nothing: between G2P and the advection it keeps them
/// apart (two passes), as the pipeline ran them before they were fused.
class Nothing : public stage::Stage {
 public:
  std::string name() const override { return "test_nothing"; }
  std::string describe() const override { return "nothing"; }
  void run(FluidState&) override {}
};
}  // namespace

TEST(TimeStep, G2PInTheAdvectionsPassMovesEveryParticleAsTheTwoPassesDo) {
  // The advection does G2P's blend in its first RK2 sub-step, from the same
  // stencils (AdvectionStage::fuse): the same arithmetic, so the particles
  // must end bit for bit where G2P and then the advection leave them. cfl 5
  // (max_dt 1) to the impact on the far wall, where the advection splits
  // substeps, so the sub-steps after the fused one are compared too (32^3:
  // two ranks' pieces hold cfl 5's halo).
  const Scene s = test::scene_from_text(test::box_scene_text("fused", 32, "[0.25, 0.5, 1.0]", "effects = []"),
                                        {"time.cfl=5", "time.max_dt=1"});
  sim::Entry between;
  between.spec.name = "test_nothing";
  between.make = [](const Scene&, FluidState&) { return std::make_unique<Nothing>(); };
  const Registry apart = Registry::standard().with(between, "g2p");
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation fused(s, dec), two(s, dec, apart);
  ASSERT_TRUE(fused.find<flip::ToParticlesStage>()->fused());
  ASSERT_FALSE(two.find<flip::ToParticlesStage>()->fused());
  double subcycles = 0;
  while (fused.time() < 0.5) {
    const double dt = fused.stable_dt();
    fused.step(dt);
    two.step(dt);
    subcycles += fused.find<flip::AdvectionStage>()->values(fused.state())[1];
  }
  EXPECT_GT(subcycles, 0);
  const particles::Particles &a = fused.state().particles, &b = two.state().particles;
  ASSERT_EQ(a.size(), b.size());
  long long differ = 0;
  for (size_t n = 0; n < a.size(); ++n)
    for (int c = 0; c < 3; ++c) differ += a.position[n][c] != b.position[n][c] || a.velocity[n][c] != b.velocity[n][c];
  EXPECT_EQ(differ, 0) << "of " << a.size() << " particles";
}

TEST(TimeStep, AFastParticleSubcyclesOnItsOwnAsTheGridWideSplitWould) {
  // time.substep_cfl above cfl: a particle whose own speed would carry it
  // more than cfl cells in the substep takes 2^L equal RK2 steps, the
  // fewest that keep each within cfl cells, and ends bit for bit where the
  // grid-wide split into 2^L sub-steps leaves it (the same arithmetic, G2P's
  // blend in the first); a slower one takes the one step it took before. A
  // swirl in the plane of two axes the ranks do not split (16^3, cfl 1,
  // dt 0.01 s): 0.3 to 4.4 cells per substep, levels 0 to 3.
  const Scene s = dam_break({"time.cfl=1", "time.substep_cfl=2"});
  Decomposition dec(s.grid, Registry::standard().halo(s));
  Simulation sim(s, dec);
  FluidState& st = sim.state();
  st.dt = 0.01;
  const double dx = 1.0 / 16, cfl = 1, w = 40;
  int split = -1;
  for (int a = 0; a < 3; ++a) {
    const Box3i own = dec.owned(Stagger::Cell);
    if (dec.max(static_cast<long long>(own.lo[a] > 0 || own.hi[a] < 16)) > 0) split = a;
  }
  const int p = split == 0 ? 1 : 0, q = split == 2 ? 1 : 2;  // the swirl's plane
  for (int a = 0; a < 3; ++a) {
    Field& f = st.u[a];
    for_each(f.ghosted(), [&](int i, int j, int k) {
      const Index3 c{i, j, k};
      Vec3 x;
      for (int e = 0; e < 3; ++e) x[e] = (c[e] + sample_offset(f.stagger(), e)) * dx;
      f(i, j, k) = a == p ? -w * (x[q] - 0.5) : a == q ? w * (x[p] - 0.5) : 0.0;
    });
    st.u_old[a].fill(0.0);
  }
  Particles& pt = st.particles;
  const std::vector<Vec3> x0 = pt.position, v0 = pt.velocity;
  // Each particle's level from its speed at its start, by halving.
  std::vector<int> level(pt.size());
  int deepest = 0;
  long long sub_cycled = 0;
  for (size_t n = 0; n < pt.size(); ++n) {
    double cells = norm(interpolate(st.u, x0[n], 1 / dx)) * st.dt / dx;
    while (cells > cfl) {
      cells /= 2;
      ++level[n];
    }
    deepest = std::max(deepest, level[n]);
    sub_cycled += level[n] > 0;
  }
  EXPECT_EQ(dec.max(static_cast<long long>(deepest)), 3);
  ToParticlesStage g2p(0.95, 0.006);
  AdvectionStage each(cfl, 2 * cfl);
  each.fuse(g2p);
  each.run(st);
  const std::vector<Vec3> xe = pt.position, ve = pt.velocity;
  EXPECT_EQ(each.values(st)[3], static_cast<double>(dec.sum(sub_cycled)));
  // The grid-wide split into 2^L sub-steps: cfl = the grid's bound / 2^L.
  long long differ = 0;
  for (int l = 0; l <= 3; ++l) {
    pt.position = x0;
    pt.velocity = v0;
    AdvectionStage grid_wide(1.0, 1.0);
    grid_wide.run(st);  // the grid's bound, in cells per substep
    const double bound = grid_wide.values(st)[0];
    pt.position = x0;
    pt.velocity = v0;
    AdvectionStage split_in(bound / (1 << l), bound / (1 << l));
    ToParticlesStage g(0.95, 0.006);
    split_in.fuse(g);
    split_in.run(st);
    ASSERT_EQ(split_in.values(st)[1], (1 << l) - 1);
    for (size_t n = 0; n < pt.size(); ++n)
      if (level[n] == l)
        for (int c = 0; c < 3; ++c) differ += xe[n][c] != pt.position[n][c] || ve[n][c] != pt.velocity[n][c];
  }
  EXPECT_EQ(dec.sum(differ), 0) << "of " << dec.sum(static_cast<long long>(pt.size())) << " particles";
}
