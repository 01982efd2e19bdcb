// Ghost density and ghost mass (paper section 3.2, Eq. 15-19): a hand-computed
// case, the normalisation every step and its independence of the number of
// ranks, split versus ghost masses under repeated splitting, and P2G in a
// run weighing by m_G.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <memory>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>

#include "src/ghost_mass/density.hpp"
#include "src/ghost_mass/ghost_mass.hpp"
#include "src/sheets/sheets.hpp"
#include "src/sim/simulation.hpp"
#include "src/transfer/transfer.hpp"
#include "tests/common/namespaces.hpp"
#include "tests/common/test_scene.hpp"

namespace {
// 32^3 cells of 1/32 m: d0 = 1/64 m; alpha5 d0 = d0.
Scene ghost_scene() {
  return test::scene_from_text(
      test::box_scene_text("ghost", 32, "[0.1, 0.1, 0.1]", "effects = [\"thin_sheets\", \"ghost_mass\"]"));
}

void add_owned(Particles& p, const Decomposition& dec, const Vec3& x, double m, std::int64_t id) {
  if (dec.owner_of_cell(dec.cell_of(x)) == dec.rank()) p.push_back(x, {}, m, id);
}

/// (id, value) of all particles on every rank, by id.
std::map<std::int64_t, double> by_id(const Particles& p, const std::vector<double>& v, const Decomposition& dec) {
  std::vector<char> mine(p.size() * 16);
  for (size_t i = 0; i < p.size(); ++i) {
    std::memcpy(mine.data() + 16 * i, &p.id[i], 8);
    std::memcpy(mine.data() + 16 * i + 8, &v[i], 8);
  }
  const std::vector<char> all = dec.allgather(mine);
  std::map<std::int64_t, double> out;
  for (size_t o = 0; o < all.size(); o += 16) {
    std::int64_t id;
    double x;
    std::memcpy(&id, all.data() + o, 8);
    std::memcpy(&x, all.data() + o + 8, 8);
    out[id] = x;
  }
  return out;
}
}  // namespace

TEST(GhostMass, HandComputedEq15To19) {
  // Three particles in an L (legs d0/2) and one alone, around the domain
  // centre, where the subdomains of 2 and 4 ranks meet. With W_smooth of
  // radius d0: rho_G = 1 + 3/4 + 3/4 = 5/2 at the corner, 1 + 3/4 + 1/2 = 9/4
  // at the ends (their distance is d0/sqrt(2)), 1 alone. Scaled by 5/2:
  // 1, 9/10, 9/10, 2/5, sum 16/5; sigma_target = 1 + 2 + 3 + 4 = 10, so
  // m_G = 25/8, 45/16, 45/16, 5/4.
  const Scene s = ghost_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0;
  const Vec3 c{0.5 - 0.25 * d0, 0.5 - 0.25 * d0, 0.5 - 0.25 * d0};
  Particles p;
  add_owned(p, dec, c, 1.0, 0);
  add_owned(p, dec, c + Vec3{0.5 * d0, 0, 0}, 2.0, 1);
  add_owned(p, dec, c + Vec3{0, 0.5 * d0, 0}, 3.0, 2);
  add_owned(p, dec, c + Vec3{0, 0, 10 * d0}, 4.0, 3);
  GhostMass g(s.flip.sharp_radius * s.constants.d0, dec, p);
  EXPECT_EQ(g.sigma_target(), 10.0);
  const double rho_max = g.pass(p);
  EXPECT_EQ(rho_max, 2.5);  // sums of 2^-50 multiples of exact terms: exact
  const auto rho = by_id(p, g.ghost_density(), dec);
  const auto mg = by_id(p, p[g.attribute()], dec);
  const double rho_want[] = {2.5, 2.25, 2.25, 1.0}, mg_want[] = {25.0 / 8, 45.0 / 16, 45.0 / 16, 5.0 / 4};
  for (std::int64_t id = 0; id < 4; ++id) {
    EXPECT_EQ(rho.at(id), rho_want[id]) << id;
    // 9/10 is rounded to 2^-52 and there is one division and one product:
    // a few units of double round-off.
    EXPECT_NEAR(mg.at(id), mg_want[id], 4e-16 * mg_want[id]) << id;
  }
  const GhostReport r = g.report(p);
  EXPECT_NEAR(r.sum, 10.0, 1e-15 * 10);
  EXPECT_NEAR(r.min, 1.25, 1e-15);
  EXPECT_NEAR(r.max, 25.0 / 8, 4e-15);
  const auto m = by_id(p, p.mass, dec);
  for (std::int64_t id = 0; id < 4; ++id) EXPECT_EQ(m.at(id), static_cast<double>(id + 1));  // stored mass untouched
}

TEST(GhostMass, Eq15SumsEveryPairWithinTheRadiusOnce) {
  // ghost_densities evaluates each pair once, from its lower slot, in
  // four-lane vectors masked past a run's end: against the sum over all
  // pairs, on a random cloud two buckets wide along x (so that a run ends
  // at a row's end, where the next slots are the next row's first points,
  // as near as a bucket in y) with 1 in 8 points standing for halo copies.
  const double r = 1.0 / 64;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ux(0, 4 * r), uyz(0, 12 * r);
  std::vector<Vec3> x(3000);
  for (Vec3& q : x) q = {ux(rng), uyz(rng), uyz(rng)};
  x[1] = x[0];  // a coincident pair: w = 1 both ways
  std::vector<const Vec3*> pts;
  for (const Vec3& q : x) pts.push_back(&q);
  const size_t own = x.size() - x.size() / 8;
  const particles::NeighbourGrid grid(pts, 2 * r);
  std::vector<double> rho(x.size(), -1);
  const double rho_max = ghostflip::ghost_mass::ghost_densities(grid, own, r, rho);
  double want_max = 0;
  for (size_t i = 0; i < own; ++i) {
    double sum = 0;
    int terms = 0;  // the terms near or inside the radius
    for (const Vec3& q : x) {
      const double w = 1 - dot(q - x[i], q - x[i]) / (r * r);
      sum += std::round(std::max(0.0, w) * 0x1p50) * 0x1p-50;
      terms += w > -1e-12;
    }
    // Each term is max(0, w) rounded to a multiple of 2^-50; w's own
    // roundings here and in the kernel (fused multiply-adds in its AVX2
    // clone) differ by a few units of 2^-53, so a term by at most one unit
    // of 2^-50, and the sum by one per term.
    EXPECT_NEAR(rho[i], sum, terms * 0x1p-50) << i;
    want_max = std::max(want_max, rho[i]);
  }
  EXPECT_EQ(rho_max, want_max);
  for (size_t i = own; i < x.size(); ++i) EXPECT_EQ(rho[i], -1) << "halo copy " << i << " written";
  // The runs are found from the bucket a point lies in and the neighbour on
  // its side, which reach a radius only where the buckets are two radii wide.
  const particles::NeighbourGrid narrow(pts, 1.5 * r);
  EXPECT_THROW(ghostflip::ghost_mass::ghost_densities(narrow, own, r, rho), std::logic_error);
}

namespace {
struct SplitRun {
  std::map<std::int64_t, double> ghost;                 ///< m_G by id at the end
  std::vector<double> min_split, min_ghost, mean_mass;  ///< per step: min stored mass, min m_G, sigma/N
  double worst_sum = 0;                                 ///< max |sum m_G - sigma| / sigma over the steps
};
/// A disc sheet stretched radially (as in test_sheets), the sheet stage
/// inserting into it every step and the ghost mass computed after it.
SplitRun stretch(const Scene& s, Decomposition::Scope scope, int steps) {
  Decomposition dec(s.grid, 3, scope);
  const double d0 = s.constants.d0;
  const Vec3 c{0.5, 0.5, 0.5 + 0.25 * d0};
  Particles p;
  std::int64_t id = 0;
  for (int j = -6; j <= 6; ++j)
    for (int i = -6; i <= 6; ++i, ++id)
      if (i * i + j * j <= 36) add_owned(p, dec, c + Vec3{i * d0, j * d0, 0}, 1.0, id);
  SheetStage st = test::sheet_stage(s, dec, p);
  GhostMass g(s.flip.sharp_radius * s.constants.d0, dec, p);
  st.set_density_mass(g.attribute());
  SplitRun out;
  for (int step = 0; step < steps; ++step) {
    for (size_t i = 0; i < p.size(); ++i) {
      p.velocity[i] = 1.0 * (p.position[i] - c);
      p.velocity[i].z = 0;
    }
    st.pass(p);
    g.pass(p);
    const GhostReport r = g.report(p);
    out.worst_sum = std::max(out.worst_sum, std::abs(r.sum - g.sigma_target()) / g.sigma_target());
    out.min_ghost.push_back(r.min);
    out.min_split.push_back(dec.min(p.size() ? *std::min_element(p.mass.begin(), p.mass.end()) : 1e300));
    out.mean_mass.push_back(g.sigma_target() / static_cast<double>(dec.sum(static_cast<long long>(p.size()))));
    for (size_t i = 0; i < p.size(); ++i) p.position[i] += 0.02 * p.velocity[i];
    dec.migrate(p);
  }
  out.ghost = by_id(p, p[g.attribute()], dec);
  return out;
}
}  // namespace

TEST(GhostMass, OverTheSheetStagesGridTheSameBits) {
  // The pipeline hands the sheet stage's grid (buckets of alpha1 d0 / 2,
  // halo copies within alpha1 d0) to the ghost-mass stage when the pass
  // changed no particle (FluidState::shared_grid). Over it Eq. 15-19 must
  // give the bits of the stage's own halo gather and grid: the extra points
  // lie beyond the radius and the sums are integers. A jittered block at
  // rest across the ranks' boundaries (no pair moves apart, Eq. 7, so
  // nothing is inserted) and a few points alone.
  const Scene s = ghost_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.3 * d0, 0.3 * d0);
  Particles p;
  std::int64_t id = 0;
  for (int k = -8; k < 8; ++k)
    for (int j = -8; j < 8; ++j)
      for (int i = -8; i < 8; ++i, ++id) {
        const Vec3 x{0.5 + (i + 0.5) * d0 + jitter(rng), 0.5 + (j + 0.5) * d0 + jitter(rng),
                     0.5 + (k + 0.5) * d0 + jitter(rng)};
        add_owned(p, dec, x, 1.0, id);
      }
  for (int q = 0; q < 5; ++q, ++id) add_owned(p, dec, {0.2 + 0.1 * q, 0.8, 0.3}, 1.0, id);
  SheetStage st = test::sheet_stage(s, dec, p);
  GhostMass g(s.flip.sharp_radius * d0, dec, p);
  st.set_density_mass(g.attribute());
  std::shared_ptr<const NeighbourGrid> grid;
  const SheetReport r = st.pass(p, true, &grid);
  ASSERT_EQ(r.inserted + r.removed, 0);
  ASSERT_TRUE(grid) << "an unchanged pass leaves its grid";
  g.pass(p);
  const std::vector<double> rho_own = g.ghost_density(), mg_own = p[g.attribute()];
  std::fill(p[g.attribute()].begin(), p[g.attribute()].end(), 0.0);
  g.pass(p, grid.get(), test::sheet_params(s).alpha1 * d0);
  ASSERT_EQ(g.ghost_density().size(), rho_own.size());
  for (size_t i = 0; i < p.size(); ++i) {
    EXPECT_EQ(g.ghost_density()[i], rho_own[i]) << p.id[i];  // integer sums: the same bits
    EXPECT_EQ(p[g.attribute()][i], mg_own[i]) << p.id[i];
  }
  // A grid that does not reach the radius is not used: the pass builds its
  // own and gives the same bits again.
  g.pass(p, grid.get(), 0.5 * s.flip.sharp_radius * d0);
  for (size_t i = 0; i < p.size(); ++i) EXPECT_EQ(p[g.attribute()][i], mg_own[i]) << p.id[i];
  // A pass that inserts leaves no grid: its particles are no longer the
  // grid's. A one-layer disc at spacing 2 d0 moving apart: every pair of
  // neighbours has an empty midpoint (Eq. 5-7).
  Particles q;
  id = 0;
  const Vec3 c{0.5, 0.5, 0.5 + 0.25 * d0};
  for (int j = -6; j <= 6; ++j)
    for (int i = -6; i <= 6; ++i, ++id)
      if (i * i + j * j <= 36) add_owned(q, dec, c + Vec3{2 * i * d0, 2 * j * d0, 0}, 1.0, id);
  SheetStage sq = test::sheet_stage(s, dec, q);
  for (size_t i = 0; i < q.size(); ++i) q.velocity[i] = {q.position[i].x - c.x, q.position[i].y - c.y, 0};
  std::shared_ptr<const NeighbourGrid> none;
  ASSERT_GT(sq.pass(q, true, &none).inserted, 0);
  EXPECT_FALSE(none);
}

TEST(GhostMass, NormalisedEveryStepAndIndependentOfRanks) {
  const Scene s = ghost_scene();
  const SplitRun par = stretch(s, Decomposition::Scope::World, 40);
  const SplitRun ser = stretch(s, Decomposition::Scope::Self, 40);  // each rank alone: the serial reference
  // Eq. 19 sums to sigma_target up to the rounding of one division and one
  // product per particle and of the compensated sum: far below 1e-12.
  EXPECT_LT(par.worst_sum, 1e-12);
  EXPECT_LT(ser.worst_sum, 1e-12);
  ASSERT_EQ(par.ghost.size(), ser.ghost.size());
  ASSERT_GT(par.ghost.size(), 300u);  // the sheet has been split many times
  // rho_G and the normalising sum are integer sums, independent of the
  // order of terms: m_G agrees to the round-off of the positions (1e-12 d0
  // moves rho_G by ~1e-12 at most, so 1e-11 relative bounds it).
  double worst = 0;
  for (const auto& [id, m] : par.ghost) {
    ASSERT_TRUE(ser.ghost.count(id)) << id;
    worst = std::max(worst, std::abs(m - ser.ghost.at(id)) / m);
  }
  EXPECT_LT(worst, 1e-11);
}

TEST(GhostMass, SplitMassesDecayGhostMassesStayBounded) {
  // The paper's Figure 6: under repeated splitting, split masses fall like
  // (2/3)^k (k splits of a particle's ancestry); ghost masses stay within a
  // band set by the geometric density alone: m_G / (sigma/N) = rho_G /
  // mean(rho_G), and rho_G lies in [1, 1 + neighbours within d0].
  const Scene s = ghost_scene();
  const SplitRun r = stretch(s, Decomposition::Scope::World, 40);
  const size_t n = r.min_split.size();
  // Split: the lightest particle has been split at least 4 times, and the
  // lightest mass only falls (nothing here is removed to return mass).
  EXPECT_LT(r.min_split[n - 1], std::pow(2.0 / 3.0, 4));
  for (size_t k = 1; k < n; ++k) EXPECT_LE(r.min_split[k], r.min_split[k - 1]) << "step " << k;
  // Relative to the mean mass sigma/N it ends far below the ghost band.
  EXPECT_LT(r.min_split[n - 1] / r.mean_mass[n - 1], 0.5);
  // Ghost: every step, the lightest particle keeps at least a quarter of the
  // mean mass, however many splits there were (rho_G <= 4 here: at most
  // three neighbours closer than d0 in a sheet whose pairs are >= 0.8 d0
  // apart at insertion).
  for (size_t k = 0; k < n; ++k) EXPECT_GT(r.min_ghost[k] / r.mean_mass[k], 0.25) << "step " << k;
  if (PetscGlobalRank == 0)
    std::printf("after %zu steps: split min %.3g, ghost min %.3g, mean %.3g (masses in m0)\n", n, r.min_split[n - 1],
                r.min_ghost[n - 1], r.mean_mass[n - 1]);
}

namespace {
/// What the P2G probe saw, over all ranks' owned faces of every substep.
struct P2GProbe {
  double vs_ghost = 0;  ///< max |u - P2G(m_G)| where P2G has weight
  double vs_mass = 0;   ///< max |u - P2G(stored mass)| there
  double spread = 0;    ///< max |m_G / m - 1|
  long long faces = 0, runs = 0;
};
/// Core stage before P2G: a velocity field that varies within a cell, so
/// that P2G's mass weights change its face values (a uniform one would
/// come out the same under any masses).
class Shear : public stage::Stage {
 public:
  std::string name() const override { return "test_shear"; }
  std::string describe() const override { return "test shear"; }
  void run(stage::FluidState& s) override {
    for (size_t i = 0; i < s.particles.size(); ++i) {
      const Vec3& x = s.particles.position[i];
      s.particles.velocity[i] = {std::sin(40 * x.y), std::cos(30 * x.z), std::sin(50 * x.x)};
    }
  }
};
/// Core stage after P2G: the face velocities P2G left (where it had weight;
/// the extrapolation fills only the others) against P2G run here with m_G
/// and with the stored mass.
class P2GCheck : public stage::Stage {
 public:
  P2GCheck(const transfer::P2GKernel& k, P2GProbe* out) : kernel_(k), out_(out) {}
  std::string name() const override { return "test_p2g_check"; }
  std::string describe() const override { return "test P2G check"; }
  void run(stage::FluidState& s) override {
    const Particles& p = s.particles;
    const auto& mg = p[p.require("ghost_mass")];
    MacField ug = s.dec.make_mac(), wg = s.dec.make_mac(), um = s.dec.make_mac(), wm = s.dec.make_mac();
    transfer::particles_to_grid(p, mg, kernel_, s.dec, ug, wg);
    transfer::particles_to_grid(p, p.mass, kernel_, s.dec, um, wm);
    double vs_ghost = 0, vs_mass = 0, spread = 0;
    long long faces = 0;
    for (int a = 0; a < 3; ++a)
      for_each(s.dec.owned(face_stagger(a)), [&](int i, int j, int k) {
        if (!(wg[a](i, j, k) > 0)) return;
        ++faces;
        vs_ghost = std::max(vs_ghost, std::abs(s.u[a](i, j, k) - ug[a](i, j, k)));
        vs_mass = std::max(vs_mass, std::abs(s.u[a](i, j, k) - um[a](i, j, k)));
      });
    for (size_t i = 0; i < p.size(); ++i) spread = std::max(spread, std::abs(mg[i] / p.mass[i] - 1));
    out_->vs_ghost = std::max(out_->vs_ghost, s.dec.max(vs_ghost));
    out_->vs_mass = std::max(out_->vs_mass, s.dec.max(vs_mass));
    out_->spread = std::max(out_->spread, s.dec.max(spread));
    out_->faces += s.dec.sum(faces);
    ++out_->runs;
  }

 private:
  transfer::P2GKernel kernel_;
  P2GProbe* out_;
};
sim::Entry core_entry(const std::string& name, std::function<std::unique_ptr<stage::Stage>()> make) {
  sim::Entry e;
  e.spec.name = name;
  e.make = [make](const scene::Scene&, stage::FluidState&) { return make(); };
  return e;
}
}  // namespace

TEST(GhostMass, P2GWeighsByGhostMassInGhostMode) {
  // Paper section 3.2: "m_G is used when rasterizing the velocity of water
  // particles in the Eulerian grid" (Eq. 10 with m_i = m_G). A dam break
  // with effects thin_sheets and ghost_mass, both kernels, probed inside
  // the pipeline: the face velocities after P2G are exactly those of P2G
  // with m_G (the same function on the same inputs: equal bits), and not
  // those of the stored mass, which differ (m_G departs from m near the
  // surface, where rho_G falls, and the velocity varies within a cell).
  for (const std::string kernel : {"trilinear", "sharp"}) {
    P2GProbe probe;
    const Scene s = test::scene_from_text(
        test::box_scene_text("ghost_p2g", 16, "[0.25, 0.5, 0.5]", "effects = [\"thin_sheets\", \"ghost_mass\"]"),
        {"flip.kernel=\"" + kernel + "\""});
    const transfer::P2GKernel k{s.flip.kernel, s.flip.sharp_radius * s.constants.d0, s.flip.sharp_clamp};
    const sim::Registry reg =
        Registry::standard()
            .with(core_entry("test_shear", [] { return std::make_unique<Shear>(); }), "ghost_mass")
            .with(core_entry("test_p2g_check", [&] { return std::make_unique<P2GCheck>(k, &probe); }), "p2g");
    Decomposition dec(s.grid, reg.halo(s));
    Simulation sim(s, dec, reg);
    for (int step = 0; step < 2; ++step) sim.step(sim.stable_dt(), false);
    ASSERT_EQ(probe.runs, 2) << kernel;
    EXPECT_GT(probe.faces, 1000) << kernel;
    EXPECT_EQ(probe.vs_ghost, 0.0) << kernel;
    // The premises: m_G is not the stored mass, and P2G with the stored mass
    // differs from P2G with m_G by far more than round-off (1e-14 of |u| <= 1).
    EXPECT_GT(probe.spread, 0.1) << kernel;
    EXPECT_GT(probe.vs_mass, 1e-6) << kernel;
    if (dec.rank() == 0)
      std::printf("figure: %s P2G: m_G within %.2g of m, stored-mass P2G off by up to %.2g m/s\n", kernel.c_str(),
                  probe.spread, probe.vs_mass);
  }
}
