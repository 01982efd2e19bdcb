// The thin-sheet stage (paper section 3.1): detection (Eq. 1-4), insertion
// into a stretched sheet (Eq. 5-9), removal (Eq. 13-14), mass conservation and
// independence of the inserted set from the number of ranks.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <numeric>
#include <tuple>

#include "src/sheets/sheets.hpp"
#include "src/sheets/support.hpp"
#include "tests/common/namespaces.hpp"
#include "tests/common/test_scene.hpp"

namespace {
// 32^3 cells of 1/32 m: d0 = 1/64 m; alpha1 d0 = 4 d0 = 2 cells.
Scene sheet_scene(const std::vector<std::string>& o = {}) {
  return test::scene_from_text(test::box_scene_text("sheets", 32, "[0.1, 0.1, 0.1]", "effects = [\"thin_sheets\"]"), o);
}

/// Adds the lattice points x0 + d0*(i, j, k) owned by this rank.
void add_lattice(Particles& p, const Decomposition& dec, const Vec3& x0, const Index3& n, const Vec3& spacing,
                 double mass, std::int64_t id0) {
  for (int k = 0; k < n[2]; ++k)
    for (int j = 0; j < n[1]; ++j)
      for (int i = 0; i < n[0]; ++i) {
        const Vec3 x{x0.x + i * spacing.x, x0.y + j * spacing.y, x0.z + k * spacing.z};
        if (dec.owner_of_cell(dec.cell_of(x)) != dec.rank()) continue;
        p.push_back(x, {}, mass, id0 + i + n[0] * (j + static_cast<std::int64_t>(n[1]) * k));
      }
}

struct AllParticles {
  std::vector<Vec3> x;
  std::vector<double> m;
};
AllParticles gather(const Particles& p, const Decomposition& dec) {
  std::vector<char> mine(p.size() * 4 * sizeof(double));
  for (size_t i = 0; i < p.size(); ++i) {
    double r[4] = {p.position[i].x, p.position[i].y, p.position[i].z, p.mass[i]};
    std::memcpy(mine.data() + i * sizeof r, r, sizeof r);
  }
  const std::vector<char> all = dec.allgather(mine);
  AllParticles out;
  for (size_t o = 0; o < all.size(); o += 4 * sizeof(double)) {
    double r[4];
    std::memcpy(r, all.data() + o, sizeof r);
    out.x.push_back({r[0], r[1], r[2]});
    out.m.push_back(r[3]);
  }
  return out;
}

int dec_rank() {
  int r = 0;
  MPI_Comm_rank(PETSC_COMM_WORLD, &r);
  return r;
}

double attr(const Particles& p, const char* name, size_t i) {
  return p[p.require(name)][i];
}
}  // namespace

TEST(Sheets, BlockAtRestHasNoThinInterior) {
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0;
  Particles p;
  const Vec3 lo{0.3, 0.3, 0.3};
  const int n = 20;
  add_lattice(p, dec, lo, {n, n, n}, {d0, d0, d0}, s.constants.density * d0 * d0 * d0, 0);
  SheetStage st = test::sheet_stage(s, dec, p);
  const SheetReport r = st.pass(p);
  long long interior_thin = 0, interior = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    double edge = 1e9;
    for (int a = 0; a < 3; ++a)
      edge = std::min({edge, p.position[i][a] - lo[a], lo[a] + (n - 1) * d0 - p.position[i][a]});
    if (edge < test::sheet_params(s).alpha1 * d0 - 1e-12) continue;
    ++interior;
    interior_thin += attr(p, "thin", i) != 0;
  }
  EXPECT_GT(dec.sum(interior), 0);
  EXPECT_EQ(dec.sum(interior_thin), 0);
  EXPECT_EQ(r.inserted, 0);  // at rest nothing moves apart (Eq. 7)
  // rho0 is the density of the interior of the seeded lattice.
  double rho_mid = 0;
  for (size_t i = 0; i < p.size(); ++i)
    if (norm(p.position[i] - (lo + Vec3{10 * d0, 10 * d0, 10 * d0})) < 1e-12) rho_mid = st.density()[i];
  rho_mid = dec.max(rho_mid);
  EXPECT_NEAR(rho_mid, st.rho0(), 1e-12 * st.rho0());
}

TEST(Sheets, SingleLayerSheetIsThin) {
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0;
  Particles p;
  add_lattice(p, dec, {0.3, 0.3, 0.5 + 0.25 * d0}, {24, 24, 1}, {d0, d0, d0}, 1.0, 0);
  SheetStage st = test::sheet_stage(s, dec, p);
  st.pass(p);
  long long thin = 0;
  for (size_t i = 0; i < p.size(); ++i) thin += attr(p, "thin", i) != 0;
  EXPECT_EQ(dec.sum(thin), 24 * 24);
}

TEST(Sheets, FlagsMatchDirectEvaluation) {
  // The stage's fast paths (interior shortcut, bucket gathers, single
  // precision with a double fallback near alpha2) against Eq. 1-4 evaluated
  // directly in double over all particles: a jittered block, a curved
  // single-layer sheet leaving it, and scattered drops.
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0, h = test::sheet_params(s).alpha1 * d0;
  Particles p;
  std::uint64_t state = 12345;
  auto uniform = [&] {  // a fixed sequence on every rank
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * 0x1p-53;
  };
  std::int64_t id = 0;
  auto add = [&](const Vec3& x) {
    if (dec.owner_of_cell(dec.cell_of(x)) == dec.rank()) p.push_back(x, {}, 1.0, id);
    ++id;
  };
  const Vec3 lo{0.3, 0.3, 0.3};
  for (int k = 0; k < 14; ++k)
    for (int j = 0; j < 14; ++j)
      for (int i = 0; i < 14; ++i)
        add(lo + Vec3{(i + 0.3 * uniform()) * d0, (j + 0.3 * uniform()) * d0, (k + 0.3 * uniform()) * d0});
  for (int j = 0; j < 30; ++j)
    for (int i = 0; i < 20; ++i) {
      const double u = i * d0, bend = 0.2 * std::sin(10 * u);
      add(lo + Vec3{14 * d0 + u, (j + 0.2 * uniform()) * d0 * 0.8, 7 * d0 + bend * 0.1 + 0.1 * d0 * uniform()});
    }
  for (int n = 0; n < 200; ++n) add({0.25 + 0.5 * uniform(), 0.25 + 0.5 * uniform(), 0.7 + 0.1 * uniform()});
  const AllParticles all = gather(p, dec);
  const size_t n_own = p.size();
  std::vector<Vec3> own(p.position.begin(), p.position.end());
  SheetStage st = test::sheet_stage(s, dec, p);
  st.pass(p);
  long long thin = 0, compared = 0, mismatched = 0, near_threshold = 0;
  double worst_ratio = 0;
  for (size_t i = 0; i < n_own; ++i) {
    ASSERT_EQ(p.position[i].x, own[i].x);  // the seeded particles keep their slots (nothing removed)
    double ws = 0;
    Eigen::Vector3d m1 = Eigen::Vector3d::Zero();
    Eigen::Matrix3d m2 = Eigen::Matrix3d::Zero();
    for (const Vec3& x : all.x) {
      const Vec3 d = x - own[i];
      const double w = w_smooth(dot(d, d), h);
      if (w <= 0) continue;
      const Eigen::Vector3d e(d.x, d.y, d.z);
      ws += w;
      m1 += w * e;
      m2 += w * e * e.transpose();
    }
    const Eigen::Vector3d mean = m1 / ws;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(m2 / ws - mean * mean.transpose(), Eigen::EigenvaluesOnly);
    const double s1 = es.eigenvalues()(2);  // a lone drop (s1 = 0) is not a sheet: ratio 1
    const double ratio = s1 > 0 ? std::max(0.0, es.eigenvalues()(0)) / s1 : 1.0;
    // A ratio within round-off (1e-12) of alpha2 may go either way.
    if (std::abs(ratio - test::sheet_params(s).alpha2) < 1e-12) {
      ++near_threshold;
      continue;
    }
    const bool t = ratio <= test::sheet_params(s).alpha2;
    ++compared;
    thin += t;
    mismatched += t != (attr(p, "thin", i) != 0);
    // The ratio itself: single precision, error bound 1e-3 (see anisotropy);
    // the interior shortcut reports 1 for the bulk, which the direct
    // evaluation must find far from thin.
    const double got = attr(p, "sigma_ratio", i);
    if (got == 1.0)
      EXPECT_GT(ratio, 2 * test::sheet_params(s).alpha2) << "interior shortcut on a particle near a sheet";
    else
      worst_ratio = std::max(worst_ratio, std::abs(got - ratio));
  }
  EXPECT_EQ(dec.sum(mismatched), 0);
  EXPECT_GT(dec.sum(thin), 400);                       // the sheet and the drops
  EXPECT_LT(dec.sum(thin), dec.sum(compared) - 1000);  // and not the block
  EXPECT_LT(dec.max(worst_ratio), 1e-3);
  EXPECT_EQ(dec.sum(near_threshold), 0);
}

TEST(Sheets, StretchedBlockThinOnlyOnTheRim) {
  // A block whose rim has been stretched into a sheet (5 layers within 5 d0
  // of the centre, one layer out to 16 d0, as a column spreading on the
  // floor, paper Figure 3): the rim is thin, the thick middle is not.
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0;
  const Vec3 c{0.5, 0.5, 0.5};
  Particles lattice, p;
  add_lattice(lattice, dec, c - Vec3{16 * d0, 2 * d0, 16 * d0}, {33, 5, 33}, {d0, d0, d0}, 1.0, 0);
  auto cheb = [&](const Vec3& x) { return std::max(std::abs(x.x - c.x), std::abs(x.z - c.z)) / d0; };
  for (size_t i = 0; i < lattice.size(); ++i) {
    const Vec3& x = lattice.position[i];
    if (std::abs(x.y - c.y) < 1e-9 || cheb(x) <= 5 + 1e-9) p.push_back(x, {}, 1.0, lattice.id[i]);
  }
  SheetStage st = test::sheet_stage(s, dec, p);
  st.pass(p);
  long long thin = 0, thin_middle = 0, rim = 0, rim_thin = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const bool t = attr(p, "thin", i) != 0;
    const double r = cheb(p.position[i]);
    thin += t;
    thin_middle += t && r < 3 - 1e-9;
    if (r > 5 + test::sheet_params(s).alpha1 + 1e-9) {  // farther than the kernel reaches from the block
      ++rim;
      rim_thin += t;
    }
  }
  thin = dec.sum(thin);
  thin_middle = dec.sum(thin_middle);
  rim = dec.sum(rim);
  rim_thin = dec.sum(rim_thin);
  const long long total = dec.sum(static_cast<long long>(p.size()));
  int rank = 0;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  if (rank == 0)
    std::printf("figure: %lld of %lld particles thin, %lld of %lld rim particles\n", thin, total, rim_thin, rim);
  EXPECT_GT(rim, 0);
  EXPECT_EQ(rim_thin, rim);
  EXPECT_EQ(thin_middle, 0);
}

namespace {
/// A disc sheet in z = 0.5 stretched by the radial field u = rate (x - c);
/// returns the largest empty disc diameter (units of d0) in its inner part,
/// and checks Eq. 5-7 for every insertion and mass conservation on the way.
struct StretchResult {
  double empty_diameter = 0;
  long long count = 0;
  std::vector<Vec3> positions;
};
StretchResult stretch(const Scene& s, Decomposition::Scope scope, bool with_stage, int steps) {
  Decomposition dec(s.grid, 3, scope);
  const double d0 = s.constants.d0;
  const Vec3 c{0.5, 0.5, 0.5 + 0.25 * d0};
  Particles p;
  const int n = 13;
  Particles lattice;
  add_lattice(lattice, dec, c - Vec3{6 * d0, 6 * d0, 0}, {n, n, 1}, {d0, d0, d0}, 1.0, 0);
  for (size_t i = 0; i < lattice.size(); ++i)
    if (norm(lattice.position[i] - c) <= 6 * d0 + 1e-9) p.push_back(lattice.position[i], {}, 1.0, lattice.id[i]);
  std::unique_ptr<SheetStage> st;
  // The container walls as in a run (far from the disc: they change nothing).
  const SolidGeometry walls(s.solids, s.grid, false);
  if (with_stage) st = std::make_unique<SheetStage>(test::sheet_params(s), s.constants, dec, p);
  if (st) st->set_solids(&walls);
  const double rate = 1.0, dt = 0.02;
  double R = 6 * d0;
  const double m_total = dec.sum(std::accumulate(p.mass.begin(), p.mass.end(), 0.0));
  for (int step = 0; step < steps; ++step) {
    for (size_t i = 0; i < p.size(); ++i) {
      p.velocity[i] = rate * (p.position[i] - c);
      p.velocity[i].z = 0;
    }
    if (st) {
      const AllParticles before = gather(p, dec);
      st->pass(p);
      for (const Insertion& ins : st->last_insertions()) {
        const double d = norm(ins.pa - ins.pb);
        EXPECT_GE(d, test::sheet_params(s).alpha3 * d0 * (1 - 1e-12));  // Eq. 5
        EXPECT_LE(d, test::sheet_params(s).alpha4 * d0 * (1 + 1e-12));
        EXPECT_GT(dot(ins.pa - ins.pb, ins.ua - ins.ub), 0.0);  // Eq. 7
        for (const Vec3& x : before.x)
          EXPECT_GE(norm(x - ins.position), test::sheet_params(s).alpha3 * d0 * (1 - 1e-12));  // Eq. 6
      }
      const double m = dec.sum(std::accumulate(p.mass.begin(), p.mass.end(), 0.0));
      // Each insertion moves mass by /3 and *2/3 products: round-off only.
      EXPECT_NEAR(m, m_total, 1e-13 * m_total) << "step " << step;
    }
    for (size_t i = 0; i < p.size(); ++i) p.position[i] += dt * p.velocity[i];
    dec.migrate(p);
    R *= 1 + rate * dt;
  }
  StretchResult out;
  const AllParticles all = gather(p, dec);
  out.count = static_cast<long long>(all.x.size());
  out.positions = all.x;
  std::sort(out.positions.begin(), out.positions.end(),
            [](const Vec3& a, const Vec3& b) { return std::tie(a.x, a.y, a.z) < std::tie(b.x, b.y, b.z); });
  // Largest empty disc: the farthest a sample of the inner disc is from every particle.
  double worst = 0;
  const int ns = 60;
  for (int a = 0; a <= ns; ++a)
    for (int b = 0; b <= ns; ++b) {
      const Vec3 q = c + Vec3{(2.0 * a / ns - 1) * 0.7 * R, (2.0 * b / ns - 1) * 0.7 * R, 0};
      if (norm(q - c) > 0.7 * R) continue;
      double best = 1e300;
      for (const Vec3& x : all.x) best = std::min(best, norm(x - q));
      worst = std::max(worst, best);
    }
  out.empty_diameter = 2 * worst / d0;
  return out;
}
}  // namespace

TEST(Sheets, StretchedSheetKeepsHolesSmall) {
  const Scene s = sheet_scene();
  // 70 steps of 2% stretch: the spacing grows from 1 to 4 d0.
  const StretchResult without = stretch(s, Decomposition::Scope::World, false, 70);
  const StretchResult with = stretch(s, Decomposition::Scope::World, true, 70);
  int rank = 0;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  if (rank == 0)
    std::printf(
        "figure: largest empty disc %.2f d0 without the stage, %.2f d0 with it (alpha4 = %.1f); %lld -> %lld "
        "particles\n",
        without.empty_diameter, with.empty_diameter, test::sheet_params(s).alpha4, without.count, with.count);
  EXPECT_GT(without.empty_diameter, test::sheet_params(s).alpha4);
  EXPECT_LT(with.empty_diameter, test::sheet_params(s).alpha4);
  EXPECT_GT(with.count, without.count);
}

TEST(Sheets, InsertedSetIndependentOfRanks) {
  const Scene s = sheet_scene();
  const StretchResult par = stretch(s, Decomposition::Scope::World, true, 50);
  const StretchResult ser = stretch(s, Decomposition::Scope::Self, true, 50);  // every rank alone, the serial reference
  ASSERT_EQ(par.count, ser.count);
  double dmax = 0;
  for (size_t i = 0; i < par.positions.size(); ++i) dmax = std::max(dmax, norm(par.positions[i] - ser.positions[i]));
  EXPECT_LT(dmax, 1e-12);  // same arithmetic on the same pairs: round-off of the positions only
}

namespace {
struct RemovalCase {
  Particles p;
  std::int64_t a = 0, b = 0, x = 0;
};
/// Adds one inserted particle at `pos` with sources a, b (share 1/4 from a).
void add_inserted(Particles& p, const Decomposition& dec, const Vec3& pos, std::int64_t id, std::int64_t a,
                  std::int64_t b, double m) {
  if (dec.owner_of_cell(dec.cell_of(pos)) != dec.rank()) return;
  p.push_back(pos, {}, m, id);
  const size_t i = p.size() - 1;
  p[p.require("inserted")][i] = 1;
  p[p.require("source_a")][i] = static_cast<double>(a);
  p[p.require("source_b")][i] = static_cast<double>(b);
  p[p.require("share_a")][i] = 0.25;
}
double mass_of(const Particles& p, const Decomposition& dec, std::int64_t id) {
  double m = 0;
  for (size_t i = 0; i < p.size(); ++i)
    if (p.id[i] == id) m += p.mass[i];
  return dec.sum(m);
}
long long count_of(const Particles& p, const Decomposition& dec, std::int64_t id) {
  long long c = 0;
  for (size_t i = 0; i < p.size(); ++i) c += p.id[i] == id;
  return dec.sum(c);
}
}  // namespace

/// Runs the stage once on a configuration with one inserted particle x (mass
/// m, sources a, b with share 1/4 from a) that only the rule under test
/// removes: under "either" it must go and a, b get back m/4 and 3m/4; under
/// "both" (the other rule does not hold) it must stay. Mass is kept to
/// round-off of one addition per source.
void expect_removal(const std::string& rule, SheetStage& st, Particles& p, const Decomposition& dec, std::int64_t x,
                    std::int64_t a, std::int64_t b, double m) {
  const double total = dec.sum(std::accumulate(p.mass.begin(), p.mass.end(), 0.0));
  const double ma = mass_of(p, dec, a), mb = mass_of(p, dec, b);
  const SheetReport r = st.pass(p);
  const double total_after = dec.sum(std::accumulate(p.mass.begin(), p.mass.end(), 0.0));
  EXPECT_NEAR(total_after, total, 1e-14 * total);
  if (rule == "either") {
    EXPECT_EQ(r.removed, 1);
    EXPECT_EQ(count_of(p, dec, x), 0);
    EXPECT_DOUBLE_EQ(mass_of(p, dec, a), ma + 0.25 * m);  // the share from a goes back to a
    EXPECT_DOUBLE_EQ(mass_of(p, dec, b), mb + 0.75 * m);
  } else {
    EXPECT_EQ(r.removed, 0);
    EXPECT_EQ(count_of(p, dec, x), 1);
  }
}

TEST(Sheets, RemovalEq13DenseAndNotThin) {
  for (const std::string rule : {"either", "both"}) {
    const Scene s = sheet_scene({"sheets.removal=\"" + rule + "\""});
    Decomposition dec(s.grid, 3);
    const double d0 = s.constants.d0;
    Particles p;
    add_lattice(p, dec, {0.4, 0.4, 0.4}, {12, 12, 12}, {d0, d0, d0}, 1.0, 0);
    SheetStage st = test::sheet_stage(s, dec, p);
    // Inside the block at a lattice cell centre: 0.87 d0 from its neighbours
    // (> alpha7 d0, so Eq. 14 does not hold).
    const std::int64_t a = 6 + 12 * (6 + 12 * 6), b = a + 1, x = 100000;
    add_inserted(p, dec, Vec3{0.4, 0.4, 0.4} + Vec3{6.5 * d0, 6.5 * d0, 6.5 * d0}, x, a, b, 0.3);
    expect_removal(rule, st, p, dec, x, a, b, 0.3);
  }
}

TEST(Sheets, RemovalEq14TooClose) {
  for (const std::string rule : {"either", "both"}) {
    const Scene s = sheet_scene({"sheets.removal=\"" + rule + "\""});
    Decomposition dec(s.grid, 3);
    const double d0 = s.constants.d0;
    Particles p;
    const Vec3 lo{0.3, 0.3, 0.5 + 0.25 * d0};
    add_lattice(p, dec, lo, {20, 20, 1}, {d0, d0, d0}, 1.0, 0);  // a sheet: thin, light (Eq. 13 false)
    SheetStage st = test::sheet_stage(s, dec, p);
    const std::int64_t a = 10 + 20 * 10, b = a + 20, x = 100000;
    add_inserted(p, dec, lo + Vec3{10 * d0 + 0.1 * d0, 10 * d0, 0}, x, a, b, 0.6);  // 0.1 d0 from a
    expect_removal(rule, st, p, dec, x, a, b, 0.6);
  }
}

TEST(Sheets, OrphanGivesItsMassToTheNearestSeededParticle) {
  // An inserted particle that Eq. 13 removes but whose two sources no longer
  // exist (they were inserted particles, removed before): its mass goes to
  // the nearest seeded particle within alpha1 d0 (a lattice point 0.87 d0
  // away, the nearest of eight at that distance by id), instead of keeping
  // a particle the sheet no longer needs. Mass exact to one addition.
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0;
  Particles p;
  add_lattice(p, dec, {0.4, 0.4, 0.4}, {12, 12, 12}, {d0, d0, d0}, 1.0, 0);
  SheetStage st = test::sheet_stage(s, dec, p);
  const std::int64_t x = 100000, gone_a = 90000, gone_b = 90001;
  add_inserted(p, dec, Vec3{0.4, 0.4, 0.4} + Vec3{6.5 * d0, 6.5 * d0, 6.5 * d0}, x, gone_a, gone_b, 0.3);
  const double total = dec.sum(std::accumulate(p.mass.begin(), p.mass.end(), 0.0));
  const std::int64_t nearest = 6 + 12 * (6 + 12 * 6);  // the lowest id of the eight lattice points around
  const double before = mass_of(p, dec, nearest);
  const SheetReport r = st.pass(p);
  EXPECT_EQ(r.removed, 1);
  EXPECT_EQ(count_of(p, dec, x), 0);
  EXPECT_DOUBLE_EQ(mass_of(p, dec, nearest), before + 0.3);
  EXPECT_NEAR(dec.sum(std::accumulate(p.mass.begin(), p.mass.end(), 0.0)), total, 1e-14 * total);
}

TEST(Sheets, FilmOnAWallIsSupportedNotThin) {
  // A one-layer film lying on the floor (particles d0/2 above it) is, with
  // the walls as support (the half-space of liquid they stand for), the
  // surface of a liquid, not a sheet; the same layer in mid-air is thin,
  // and so is the film when the stage is told of no walls.
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0, m0 = s.constants.m0();
  const SolidGeometry walls(s.solids, s.grid, false);
  auto thin_count = [&](double y, bool with_walls) {
    Particles p;
    add_lattice(p, dec, {0.3, y, 0.3}, {24, 1, 24}, {d0, d0, d0}, m0, 0);
    SheetStage st = test::sheet_stage(s, dec, p);
    if (with_walls) st.set_solids(&walls);
    st.pass(p);
    long long thin = 0;
    for (size_t i = 0; i < p.size(); ++i) thin += attr(p, "thin", i) != 0;
    return dec.sum(thin);
  };
  EXPECT_EQ(thin_count(0.5 * d0, true), 0) << "a film on the floor";
  EXPECT_EQ(thin_count(0.5, true), 24 * 24) << "the same layer in mid-air";
  EXPECT_EQ(thin_count(0.5 * d0, false), 24 * 24) << "the film without walls";
}

TEST(Sheets, WallSupportGivesTheBulkDensityAtAWall) {
  // A block of the seeded lattice in a corner of the box (three walls): with
  // the walls as support, a particle at a wall, an edge or the corner sees
  // the density of the bulk (Eq. 11), as if the lattice went on into the
  // walls. Against one wall the continuum half-space and the lattice's
  // layers are the midpoint rule of the same integral (second order in
  // d0/h); at edges and corners the overlap's quadrature (16^3 cubes over the
  // ball) adds its own error, which converges with the grid: 3.2%, 1.2%,
  // 0.76%, 0.72% with 8, 12, 16, 24 cubes per axis, so 0.7% is the lattice's.
  // 1% allowed (the 16-grid's measured 0.76% plus margin). Without the walls
  // a wall particle's density is about half the bulk's.
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0, m0 = s.constants.m0();
  const SolidGeometry walls(s.solids, s.grid, false);
  Particles p;
  add_lattice(p, dec, {0.5 * d0, 0.5 * d0, 0.5 * d0}, {16, 16, 16}, {d0, d0, d0}, m0, 0);
  SheetStage st = test::sheet_stage(s, dec, p);
  st.set_solids(&walls);
  st.pass(p);
  double worst = 0;
  long long checked = 0, thin = 0;
  const double h = test::sheet_params(s).alpha1 * d0;
  for (size_t i = 0; i < p.size(); ++i) {
    const Vec3& x = p.position[i];
    if (x.x > 16 * d0 - h || x.y > 16 * d0 - h || x.z > 16 * d0 - h) continue;  // away from the free faces
    if (std::min({x.x, x.y, x.z}) > h) continue;                                // near a wall only
    worst = std::max(worst, std::abs(st.density()[i] / st.rho0() - 1));
    thin += attr(p, "thin", i) != 0;
    ++checked;
  }
  worst = dec.max(worst);
  EXPECT_GT(dec.sum(checked), 100);
  EXPECT_EQ(dec.sum(thin), 0);
  EXPECT_LT(worst, 0.01);
  if (dec.rank() == 0) std::printf("figure: density at the walls within %.2e of rho0\n", worst);
}

TEST(Sheets, SupportMomentsMatchQuadrature) {
  // The liquid a solid stands for (sheets/support.hpp) against brute-force
  // quadrature of the same union of half-spaces (192^3 cubes, in or out, no
  // ramp: its boundary error is about one cube's share, 1/192 of the
  // boundary's weight): one plane at several distances, an edge and a corner
  // of perpendicular walls, two facing walls, and a wall with a plane at 45
  // degrees. Every moment within 1% of the ball's total weight (units of its
  // own scale: w, w h, w h^2).
  const double h = 1.0, d0 = 0.25, m0 = 2.0;
  const Vec3 x{1, 0, 0}, y{0, 1, 0}, z{0, 0, 1};
  const Vec3 diag = (1.0 / std::sqrt(2.0)) * Vec3{1, 1, 0};
  const std::vector<std::vector<Plane>> cases = {{{0.0, y}},
                                                 {{0.3, y}},
                                                 {{0.9, y}},
                                                 {{0.2, y}, {0.35, x}},
                                                 {{0.1, y}, {0.2, x}, {0.3, z}},
                                                 {{0.2, y}, {0.4, -1.0 * y}},
                                                 {{0.25, y}, {0.1, diag}}};
  const double ball = 8 * M_PI / 15 / (d0 * d0 * d0);  // the whole ball's weight
  for (size_t c = 0; c < cases.size(); ++c) {
    Moments a;
    add_support(a, cases[c], h, d0, m0);
    const Moments b = support_by_quadrature(cases[c], h, d0, m0, 192);
    double worst = std::abs(a.ws - b.ws);
    worst = std::max(worst, std::abs(a.rho - b.rho) / m0);
    for (int k = 0; k < 3; ++k) worst = std::max(worst, std::abs(a.m1[k] - b.m1[k]) / h);
    for (int k = 0; k < 6; ++k) worst = std::max(worst, std::abs(a.m2[k] - b.m2[k]) / (h * h));
    EXPECT_LT(worst / ball, 0.01) << "case " << c;
    if (dec_rank() == 0)
      std::printf("support case %zu: largest difference %.2e of the ball's weight\n", c, worst / ball);
  }
  // Two planes through the particle facing each other: the whole ball.
  Moments full;
  add_support(full, {{0.0, y}, {0.0, -1.0 * y}}, h, d0, m0);
  EXPECT_NEAR(full.ws, ball, 1e-12 * ball);
}
