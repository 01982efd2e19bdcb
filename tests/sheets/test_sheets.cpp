// The thin-sheet stage (paper section 3.1): detection (Eq. 1-4), insertion
// into a stretched sheet (Eq. 5-9), removal (Eq. 13-14), mass conservation and
// independence of the inserted set from the number of ranks; Eq. 7, 8, 9, 11
// and 13 each against its own evaluation on a configuration built for it.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <map>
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
  // a wall particle's density is about half the bulk's. The bulk shortcut is
  // off: it would settle these particles with rho0 (the next test checks it
  // against the sums).
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0, m0 = s.constants.m0();
  const SolidGeometry walls(s.solids, s.grid, false);
  Particles p;
  add_lattice(p, dec, {0.5 * d0, 0.5 * d0, 0.5 * d0}, {16, 16, 16}, {d0, d0, d0}, m0, 0);
  SheetStage st = test::sheet_stage(s, dec, p);
  st.set_solids(&walls);
  st.set_interior_shortcut(false);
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

TEST(Sheets, WallShortcutAgreesWithTheSums) {
  // The bulk shortcut counts the cells beyond a wall as full (the walls
  // support the liquid): a jittered block in a corner of the box (floor and
  // two walls), a film on the floor beside it and a one-layer sheet in
  // mid-air, with the shortcut and with the sums for every particle. The
  // thin flags must be the same, a particle the shortcut settles must be
  // far from thin by the sums (ratio above 2 alpha2), and the shortcut must
  // settle particles at the walls (else the test shows nothing).
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0, m0 = s.constants.m0(), h = test::sheet_params(s).alpha1 * d0;
  const double alpha2 = test::sheet_params(s).alpha2;
  const SolidGeometry walls(s.solids, s.grid, false);
  std::uint64_t state = 777;
  auto uniform = [&] {  // a fixed sequence on every rank
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * 0x1p-53;
  };
  Particles p;
  std::int64_t id = 0;
  auto add = [&](const Vec3& x) {
    if (dec.owner_of_cell(dec.cell_of(x)) == dec.rank()) p.push_back(x, {}, m0, id);
    ++id;
  };
  for (int k = 0; k < 20; ++k)
    for (int j = 0; j < 12; ++j)
      for (int i = 0; i < 20; ++i)
        add({(i + 0.35 + 0.3 * uniform()) * d0, (j + 0.35 + 0.3 * uniform()) * d0, (k + 0.35 + 0.3 * uniform()) * d0});
  for (int k = 0; k < 16; ++k)
    for (int i = 0; i < 16; ++i) add({(28 + i + 0.2 * uniform()) * d0, 0.5 * d0, (4 + k + 0.2 * uniform()) * d0});
  for (int k = 0; k < 16; ++k)
    for (int i = 0; i < 16; ++i) add({(30 + i + 0.2 * uniform()) * d0, 0.5, (30 + k + 0.2 * uniform()) * d0});
  Particles q = p;
  SheetStage fast = test::sheet_stage(s, dec, p), sums = test::sheet_stage(s, dec, q);
  fast.set_solids(&walls);
  sums.set_solids(&walls);
  sums.set_interior_shortcut(false);
  fast.pass(p);
  sums.pass(q);
  ASSERT_EQ(p.size(), q.size());
  long long mismatched = 0, settled_at_walls = 0, thin = 0;
  double lowest_settled = 1e300;
  for (size_t i = 0; i < p.size(); ++i) {
    ASSERT_EQ(p.id[i], q.id[i]);
    const bool t = attr(q, "thin", i) != 0;
    thin += t;
    mismatched += t != (attr(p, "thin", i) != 0);
    if (attr(p, "sigma_ratio", i) == 1.0 && attr(q, "sigma_ratio", i) != 1.0) {  // settled by the shortcut
      lowest_settled = std::min(lowest_settled, attr(q, "sigma_ratio", i));
      const Vec3& x = p.position[i];
      settled_at_walls += std::min({x.x, x.y, x.z}) < h;
    }
  }
  settled_at_walls = dec.sum(settled_at_walls);
  lowest_settled = dec.min(lowest_settled);
  EXPECT_EQ(dec.sum(mismatched), 0);
  EXPECT_GE(dec.sum(thin), 16 * 16) << "the sheet in mid-air";
  EXPECT_GT(settled_at_walls, 500);
  EXPECT_GT(lowest_settled, 2 * alpha2);
  if (dec.rank() == 0)
    std::printf("figure: %lld particles at the walls settled by the shortcut, lowest ratio by the sums %.3f\n",
                settled_at_walls, lowest_settled);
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

// --- each equation against its own evaluation here ---

namespace {
/// A particle of a hand-built configuration (every rank knows all of them
/// and holds those it owns).
struct Placed {
  Vec3 x, v;
  double m = 0;
  std::int64_t id = 0;
};
void add_placed(Particles& p, const Decomposition& dec, const std::vector<Placed>& all) {
  for (const Placed& q : all)
    if (dec.owner_of_cell(dec.cell_of(q.x)) == dec.rank()) p.push_back(q.x, q.v, q.m, q.id);
}
/// Position, velocity and mass of every particle, from its owner, by id.
struct Held {
  Vec3 x, v;
  double m = 0;
};
std::map<std::int64_t, Held> held_by_id(const Particles& p, const Decomposition& dec) {
  constexpr size_t rec = 8 + 7 * sizeof(double);
  std::vector<char> mine(p.size() * rec);
  for (size_t i = 0; i < p.size(); ++i) {
    const double r[7] = {p.position[i].x, p.position[i].y, p.position[i].z, p.velocity[i].x,
                         p.velocity[i].y, p.velocity[i].z, p.mass[i]};
    std::memcpy(mine.data() + i * rec, &p.id[i], 8);
    std::memcpy(mine.data() + i * rec + 8, r, sizeof r);
  }
  const std::vector<char> all = dec.allgather(mine);
  std::map<std::int64_t, Held> out;
  for (size_t o = 0; o < all.size(); o += rec) {
    std::int64_t id;
    double r[7];
    std::memcpy(&id, all.data() + o, 8);
    std::memcpy(r, all.data() + o + 8, sizeof r);
    out[id] = {{r[0], r[1], r[2]}, {r[3], r[4], r[5]}, r[6]};
  }
  return out;
}
/// Eq. 11 evaluated directly: sum_k m_k W_smooth(x - p_k, h) over all of them.
double density_at(const Vec3& x, const std::vector<Placed>& all, double h) {
  double rho = 0;
  for (const Placed& q : all) rho += q.m * w_smooth(dot(q.x - x, q.x - x), h);
  return rho;
}
/// Checks one insertion of the last pass: made from sources a < b at
/// their midpoint, and the particle it made holds the pair's mean velocity
/// and (m_a + m_b)/3 (mode split), while a and b keep 2/3 of theirs.
void expect_insertion(const Insertion& ins, const Placed& a, const Placed& b, const std::map<std::int64_t, Held>& now) {
  EXPECT_EQ(ins.source_a, a.id);
  EXPECT_EQ(ins.source_b, b.id);
  // The same additions and halvings as the stage: exact equality.
  const Vec3 mid = 0.5 * (a.x + b.x);
  EXPECT_EQ(ins.position.x, mid.x);
  EXPECT_EQ(ins.position.y, mid.y);
  EXPECT_EQ(ins.position.z, mid.z);
  ASSERT_TRUE(now.count(ins.id)) << ins.id;
  const Held& n = now.at(ins.id);
  const Vec3 v = 0.5 * (a.v + b.v);
  EXPECT_EQ(n.v.x, v.x);
  EXPECT_EQ(n.v.y, v.y);
  EXPECT_EQ(n.v.z, v.z);
  EXPECT_EQ(n.m, (a.m + b.m) / 3);  // one addition, one division: the stage's own arithmetic
  EXPECT_EQ(now.at(a.id).m, a.m * 2 / 3);
  EXPECT_EQ(now.at(b.id).m, b.m * 2 / 3);
}
}  // namespace

TEST(Sheets, Eq7OnlyPairsMovingApartAreCandidates) {
  // Pairs 2 d0 apart, each alone within alpha1 d0 of its particles (two
  // points: a rank-1 covariance, so both are thin), midpoint d0 from both:
  // Eq. 5 (0.8 <= 2 <= 3.5) and Eq. 6 (nothing within 0.8 d0) hold for all,
  // so Eq. 7, (p_i - p_j) . (u_i - u_j) > 0, alone decides which midpoints
  // become particles. Separating, approaching, sliding (relative velocity
  // normal to the pair: exactly 0, not > 0), slowly separating or
  // approaching at an angle, with and without a common drift; one pair
  // straddles the subdomain boundaries of 2 and 4 ranks.
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0, m0 = s.constants.m0();
  struct Case {
    Vec3 e, ui, uj;  // pair p_i = c - d0 e, p_j = c + d0 e (|e| = 1)
  };
  const Vec3 x{1, 0, 0}, y{0, 1, 0}, z{0, 0, 1}, o{0.6, 0.8, 0}, n{-0.8, 0.6, 0};  // o, n: an oblique pair, its normal
  const Vec3 diag = (1 / std::sqrt(3.0)) * Vec3{1, 1, 1}, drift{3, -2, 1};
  const std::vector<Case> cases = {
      {x, -0.5 * x, 0.5 * x},                           // separating
      {x, 0.5 * x, -0.5 * x},                           // approaching
      {y, Vec3{0.3, 0.2, -0.4}, Vec3{0.3, 0.2, 0.6}},   // sliding: u_i - u_j along z, normal to y
      {z, drift - 0.2 * z, drift + 0.2 * z},            // separating under a drift
      {o, Vec3{}, n + 0.05 * o},                        // mostly sliding, slowly separating
      {o, Vec3{}, n - 0.05 * o},                        // mostly sliding, slowly approaching
      {diag, drift + 0.7 * diag, drift - 0.7 * diag},   // approaching head-on
      {diag, -0.7 * diag, 0.7 * diag},                  // separating head-on
      {x, Vec3{0.1, 0.0, 0.0}, Vec3{0.4, 0.1, -0.1}}};  // separating, across the subdomains
  std::vector<Placed> all;
  for (size_t k = 0; k < cases.size(); ++k) {
    // Centres 0.15 m (9.6 d0) from the domain centre on each axis: the pairs
    // are farther than alpha1 d0 from each other; the last one at the centre.
    const Vec3 c = k + 1 < cases.size()
                       ? Vec3{0.5, 0.5, 0.5} + 0.15 * Vec3{k & 1 ? 1.0 : -1.0, k & 2 ? 1.0 : -1.0, k & 4 ? 1.0 : -1.0}
                       : Vec3{0.5, 0.5 + 0.25 * d0, 0.5 + 0.25 * d0};
    const auto id = static_cast<std::int64_t>(2 * k);
    all.push_back({c - d0 * cases[k].e, cases[k].ui, m0, id});
    all.push_back({c + d0 * cases[k].e, cases[k].uj, 1.5 * m0, id + 1});  // unequal: the split masses show
  }
  Particles p;
  add_placed(p, dec, all);
  SheetStage st = test::sheet_stage(s, dec, p);
  const SheetReport r = st.pass(p);
  const auto now = held_by_id(p, dec);
  long long want = 0;
  for (size_t k = 0; k < cases.size(); ++k) {
    const Placed &a = all[2 * k], &b = all[2 * k + 1];
    const double apart = dot(a.x - b.x, a.v - b.v);  // Eq. 7's left-hand side
    // Every case is decided far from round-off, or is exactly 0 (sliding:
    // the pair's offset has one nonzero component, the relative velocity
    // none there).
    ASSERT_TRUE(apart == 0 || std::abs(apart) > 1e-3 * d0) << "case " << k;
    const bool expected = apart > 0;
    want += expected;
    const Insertion* ins = nullptr;
    for (const Insertion& i : st.last_insertions())
      if (i.source_a == a.id && i.source_b == b.id) ins = &i;
    EXPECT_EQ(ins != nullptr, expected) << "case " << k << ": (p_i - p_j).(u_i - u_j) = " << apart;
    if (ins && expected) expect_insertion(*ins, a, b, now);
  }
  EXPECT_EQ(want, 5);
  EXPECT_EQ(r.inserted, want);  // and nothing else (no pair across cases)
}

TEST(Sheets, Eq8FirstInsertionIsTheLowestDensityCandidate) {
  // Two pairs along x in one plane (so all four particles are thin), their
  // particles d0 either side of x = 0, pair A at y = 0 (masses 2 m0), pair B
  // at y = d0/2 (0.8 and 1.2 m0); velocities move every pair of them that
  // Eq. 5 admits apart. Candidates (Eq. 5-7): A's midpoint (0, 0), B's
  // (0, d0/2) and the diagonals' common midpoint (0, d0/4), all within
  // alpha3 d0 of each other: one is inserted. Eq. 11 at them, h = 4 d0 (units
  // m0, with W = 1 - r^2/16):
  //   rho(0)    = 4 (15/16)      + 2 (1 - 1.25/16)   = 5.59375
  //   rho(1/4)  = 6 (1 - 1.0625/16)                  = 5.6015625
  //   rho(1/2)  = 4 (1 - 1.25/16) + 2 (15/16)        = 5.5625
  // Eq. 8 picks the lowest, B's midpoint (the highest would be the
  // diagonals'); the new particle has B's mean velocity and 2 m0 / 3.
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0, m0 = s.constants.m0(), h = test::sheet_params(s).alpha1 * d0;
  const Vec3 c{0.5, 0.5, 0.5 + 0.25 * d0};
  const std::vector<Placed> all = {{c + d0 * Vec3{-1, 0, 0}, {-0.5, 0, 0.3}, 2 * m0, 0},
                                   {c + d0 * Vec3{1, 0, 0}, {0.5, 0, 0.3}, 2 * m0, 1},
                                   {c + d0 * Vec3{-1, 0.5, 0}, {-0.4, 0.2, 0.3}, 0.8 * m0, 2},
                                   {c + d0 * Vec3{1, 0.5, 0}, {0.6, 0.2, 0.3}, 1.2 * m0, 3}};
  // The densities above, directly (their differences, 0.008 m0 and more, are
  // far beyond the stage's fixed-point resolution of 2^-32 m0 per term).
  const double rho_a = density_at(c, all, h), rho_x = density_at(c + Vec3{0, 0.25 * d0, 0}, all, h),
               rho_b = density_at(c + Vec3{0, 0.5 * d0, 0}, all, h);
  EXPECT_NEAR(rho_a / m0, 5.59375, 1e-14);  // sums of four exact binary fractions of m0: round-off of /m0
  EXPECT_NEAR(rho_x / m0, 5.6015625, 1e-14);
  EXPECT_NEAR(rho_b / m0, 5.5625, 1e-14);
  Particles p;
  add_placed(p, dec, all);
  SheetStage st = test::sheet_stage(s, dec, p);
  const SheetReport r = st.pass(p);
  ASSERT_EQ(r.inserted, 1);
  ASSERT_EQ(st.last_insertions().size(), 1u);
  expect_insertion(st.last_insertions()[0], all[2], all[3], held_by_id(p, dec));
  // The density it was chosen by: Eq. 11 with each of the four terms
  // rounded to a multiple of 2^-32 m0 (half a unit each at most).
  EXPECT_NEAR(st.last_insertions()[0].density, rho_b, 4 * 0.5 * m0 * 0x1p-32 * (1 + 1e-9));
}

TEST(Sheets, Eq9NextInsertionIsTheNearestCandidate) {
  // Three pairs along x in one plane, their particles 1.5 d0 either side of
  // x = 0: P0 at y = 0 (masses 0.5 m0), P1 at y = 2.2 d0 (1.4, 1.6 m0), P2 at
  // y = 2.7 d0 (1 m0). Pairs Eq. 5 admits: each pair (3 d0) and the two
  // diagonals of P1-P2 (sqrt(9.25) d0); the P0-P1 diagonals are 3.72 d0 >
  // alpha4 d0 apart, and the particles above each other (2.2, 2.7 d0) have
  // equal y and z velocities, so Eq. 7's product is exactly 0 for them.
  // Candidates at y = 0, 2.2, 2.45 and 2.7 d0 with (Eq. 11, units m0)
  //   rho(0) = 3.3375 < rho(2.7) = 4.65375 < rho(2.45) = 4.7615625 < rho(2.2) = 4.8225.
  // Eq. 8: I1 = P0's midpoint. Eq. 9: of the candidates beyond alpha3 d0 of
  // it, the nearest, P1's at 2.2 d0 (not the lowest density, P2's); that
  // drops 2.45 and 2.7 (within alpha3 d0). So two insertions, P0's and P1's,
  // in that order.
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0, m0 = s.constants.m0(), h = test::sheet_params(s).alpha1 * d0;
  const Vec3 c{0.5, 0.5 - 1.2 * d0, 0.5 + 0.25 * d0};
  auto at = [&](double px, double py) { return c + d0 * Vec3{px, py, 0}; };
  const std::vector<Placed> all = {
      {at(-1.5, 0), {-0.4, 0.2, 0.3}, 0.5 * m0, 0},   {at(1.5, 0), {0.4, 0.2, 0.3}, 0.5 * m0, 1},
      {at(-1.5, 2.2), {-0.3, 0.2, 0.3}, 1.4 * m0, 2}, {at(1.5, 2.2), {0.5, 0.2, 0.3}, 1.6 * m0, 3},
      {at(-1.5, 2.7), {-0.5, 0.2, 0.3}, 1.0 * m0, 4}, {at(1.5, 2.7), {0.5, 0.2, 0.3}, 1.0 * m0, 5}};
  // The premises, directly: the order of the densities (differences of
  // 0.06 m0 and more), and the nearest of the three beyond alpha3 d0.
  const double r0 = density_at(at(0, 0), all, h), r1 = density_at(at(0, 2.2), all, h),
               rx = density_at(at(0, 2.45), all, h), r2 = density_at(at(0, 2.7), all, h);
  // Each position carries a rounding of 2^-53 m, which moves a weight by
  // ~1e-15; six terms of O(1) m0: 1e-14 m0.
  EXPECT_NEAR(r0 / m0, 3.3375, 1e-14);
  EXPECT_NEAR(r2 / m0, 4.65375, 1e-14);
  EXPECT_NEAR(rx / m0, 4.7615625, 1e-14);
  EXPECT_NEAR(r1 / m0, 4.8225, 1e-14);
  Particles p;
  add_placed(p, dec, all);
  SheetStage st = test::sheet_stage(s, dec, p);
  const SheetReport r = st.pass(p);
  ASSERT_EQ(r.inserted, 2);
  ASSERT_EQ(st.last_insertions().size(), 2u);
  const auto now = held_by_id(p, dec);
  expect_insertion(st.last_insertions()[0], all[0], all[1], now);  // Eq. 8
  expect_insertion(st.last_insertions()[1], all[2], all[3], now);  // Eq. 9
}

TEST(Sheets, Eq11DensityIsTheDirectSum) {
  // The density of the full sum path (no particle here is in a bulk whose
  // 5^3 cells are all occupied, so the shortcut takes none) against Eq. 11
  // evaluated directly in double over all particles: a jittered block of
  // 8 d0 (4 cells), a jittered one-layer sheet and scattered drops, with
  // masses from 0.5 to 1.5 m0; first weighed by the stored mass, then by
  // another attribute (as the ghost mass weighs it, set_density_mass).
  const Scene s = sheet_scene();
  Decomposition dec(s.grid, 3);
  const double d0 = s.constants.d0, m0 = s.constants.m0(), h = test::sheet_params(s).alpha1 * d0;
  std::uint64_t state = 2468;
  auto uniform = [&] {  // a fixed sequence on every rank
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * 0x1p-53;
  };
  std::vector<Placed> all;
  std::vector<double> other;  // the second weighting
  auto add = [&](const Vec3& x) {
    all.push_back({x, {}, m0 * (0.5 + uniform()), static_cast<std::int64_t>(all.size())});
    other.push_back(m0 * (0.2 + 2 * uniform()));
  };
  // From 0.1 d0 into cell 13 to at most 7.4 d0 further: cells 13 to 16 on
  // each axis, four in a row, so no cell has the 5 in a row (2 ceil(alpha1
  // d0/dx) + 1) that the bulk shortcut needs.
  const Vec3 lo = Vec3{13.0, 13.0, 13.0} * s.grid.dx + Vec3{0.1 * d0, 0.1 * d0, 0.1 * d0};
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 8; ++j)
      for (int i = 0; i < 8; ++i) add(lo + d0 * Vec3{i + 0.3 * uniform(), j + 0.3 * uniform(), k + 0.3 * uniform()});
  for (int j = 0; j < 12; ++j)
    for (int i = 0; i < 12; ++i) add({0.45 + (i + 0.2 * uniform()) * d0, 0.3, 0.45 + (j + 0.2 * uniform()) * d0});
  for (int n = 0; n < 60; ++n) add({0.3 + 0.4 * uniform(), 0.6 + 0.1 * uniform(), 0.3 + 0.4 * uniform()});
  Vec3 bmin = all[0].x, bmax = all[0].x;
  for (const Placed& q : all)
    for (int a = 0; a < 3; ++a) {
      bmin[a] = std::min(bmin[a], q.x[a]);
      bmax[a] = std::max(bmax[a], q.x[a]);
    }
  const double extent = std::max({bmax.x - bmin.x, bmax.y - bmin.y, bmax.z - bmin.z});
  for (const bool by_other : {false, true}) {
    Particles p;
    add_placed(p, dec, all);
    const Attribute dm = p.add("density_mass");
    for (size_t i = 0; i < p.size(); ++i) p[dm][i] = other[static_cast<size_t>(p.id[i])];
    const std::vector<Vec3> own(p.position.begin(), p.position.end());
    SheetStage st = test::sheet_stage(s, dec, p);
    if (by_other) st.set_density_mass(dm);
    st.pass(p);
    ASSERT_EQ(st.density().size(), own.size());  // nothing at rest is inserted or removed
    long long bad = 0, checked = 0, shortcut = 0;
    double worst = 0;
    for (size_t i = 0; i < own.size(); ++i) {
      shortcut += st.density()[i] == st.rho0();  // what the shortcut would have set
      double rho = 0, msum = 0;
      long long n = 0;
      for (size_t k = 0; k < all.size(); ++k) {
        const double mk = by_other ? other[k] : all[k].m, r2 = dot(all[k].x - own[i], all[k].x - own[i]);
        rho += mk * w_smooth(r2, h);
        if (r2 <= 1.0001 * h * h) {
          msum += mk;
          ++n;
        }
      }
      // The stage sums in single precision where that cannot change a flag
      // (docs/sheets.md): coordinates relative to a corner of its points,
      // off by 2^-24 E (E <= the cloud's extent), so each weight 1 - r^2/h^2
      // by at most 2^-24 (7 E/h + 12) after its own roundings; the masses
      // and products 2 more units; the sum of n terms n units of the sum of
      // |terms| <= sum m. Together 2^-24 (n + 7 E/h + 14) sum m over the
      // particles within h (and just beyond it, whose weight a rounding may
      // lift above 0).
      const double tol = 0x1p-24 * (static_cast<double>(n) + 7 * extent / h + 14) * msum;
      const double err = std::abs(st.density()[i] - rho);
      worst = std::max(worst, err / tol);
      ++checked;
      if (!(err <= tol)) {
        ++bad;
        ADD_FAILURE() << "particle " << p.id[i] << ": stage " << st.density()[i] / m0 << " m0, Eq. 11 " << rho / m0
                      << " m0";
      }
    }
    bad = dec.sum(bad);
    checked = dec.sum(checked);
    worst = dec.max(worst);
    EXPECT_EQ(bad, 0);
    EXPECT_EQ(checked, static_cast<long long>(all.size()));
    EXPECT_EQ(dec.sum(shortcut), 0);
    if (dec.rank() == 0)
      std::printf("figure: Eq. 11 (%s) on %lld particles, worst %.2g of the round-off bound\n",
                  by_other ? "other mass" : "stored mass", checked, worst);
  }
}

TEST(Sheets, Eq13RemovesAboveAlpha6Rho0WithRealisticMasses) {
  // An inserted particle of the split mass (m0 + m0)/3, m0 = rho d0^3, at
  // the centre of a cubic lattice of seeded particles (mass m0) of spacing
  // s d0, centred on it: the neighbourhood has cubic symmetry, so its
  // covariance is isotropic (sigma3 = sigma1: not thin), and the nearest
  // neighbours are sqrt(3)/2 s d0 > alpha7 d0 away (Eq. 14 does not hold).
  // Eq. 13 alone then decides: removed iff rho > alpha6 rho0. With
  // rho0 = 107.75 m0 (Eq. 11 at a particle of the seeded lattice, spacing
  // d0), alpha6 rho0 = 21.55 m0; s = 1.72 gives rho = 22.28 m0 (1.034 times
  // the threshold), s = 1.76 gives 20.66 m0 (0.959 times).
  const Scene s = sheet_scene();
  const double d0 = s.constants.d0, m0 = s.constants.m0(), h = test::sheet_params(s).alpha1 * d0;
  const double alpha6 = test::sheet_params(s).alpha6;
  EXPECT_EQ(m0, s.constants.density * d0 * d0 * d0);
  // rho0 directly: m0 times the weights of the lattice within 4 d0 (each
  // k/16, exact in binary, as are their products with m0 and the sum).
  double rho0 = 0;
  for (int c = -4; c <= 4; ++c)
    for (int b = -4; b <= 4; ++b)
      for (int a = -4; a <= 4; ++a) rho0 += m0 * w_smooth(d0 * d0 * (a * a + b * b + c * c), h);
  EXPECT_EQ(rho0, 107.75 * m0);
  for (const double spacing : {1.72, 1.76}) {
    Decomposition dec(s.grid, 3);
    const Vec3 c{0.5, 0.5, 0.5};  // where the subdomains of 2 and 4 ranks meet
    std::vector<Placed> all;
    const int n = 4;  // (n - 1/2) s > alpha1: the lattice covers the kernel
    for (int k = -n; k < n; ++k)
      for (int j = -n; j < n; ++j)
        for (int i = -n; i < n; ++i)
          all.push_back(
              {c + spacing * d0 * Vec3{i + 0.5, j + 0.5, k + 0.5}, {}, m0, static_cast<std::int64_t>(all.size())});
    const double m_x = (m0 + m0) / 3;
    const std::int64_t x = 100000, a = 0, b = 1;
    std::vector<Placed> with_x = all;
    with_x.push_back({c, {}, m_x, x});
    const double rho = density_at(c, with_x, h);
    const bool above = spacing < 1.74;
    // The premise, directly: 3% or more from the threshold, far beyond the
    // stage's single-precision error (1e-5 relative; within 1e-4 rho0 of
    // the threshold it sums in double anyway).
    if (above)
      EXPECT_GT(rho, 1.03 * alpha6 * rho0);
    else
      EXPECT_LT(rho, 0.96 * alpha6 * rho0);
    Particles p;
    add_placed(p, dec, all);
    SheetStage st = test::sheet_stage(s, dec, p);
    EXPECT_DOUBLE_EQ(st.rho0(), rho0);  // the same exact sum in another order
    add_inserted(p, dec, c, x, a, b, m_x);
    const double total = dec.sum(std::accumulate(p.mass.begin(), p.mass.end(), 0.0));
    const double ma = mass_of(p, dec, a), mb = mass_of(p, dec, b);
    const SheetReport r = st.pass(p);
    EXPECT_EQ(r.inserted, 0);  // all at rest: Eq. 7 admits no pair
    EXPECT_EQ(r.removed, above ? 1 : 0) << "spacing " << spacing << ": rho = " << rho / (alpha6 * rho0)
                                        << " alpha6 rho0";
    EXPECT_EQ(count_of(p, dec, x), above ? 0 : 1);
    // Removed, its mass goes back to the sources by share_a (1/4 to a):
    // one addition each.
    EXPECT_DOUBLE_EQ(mass_of(p, dec, a), above ? ma + 0.25 * m_x : ma);
    EXPECT_DOUBLE_EQ(mass_of(p, dec, b), above ? mb + 0.75 * m_x : mb);
    // The lattice's masses are m0 = 1000 * 2^-18 kg, so their sums are
    // exact; only the terms with m_x round: a few units of 1e-16.
    EXPECT_NEAR(dec.sum(std::accumulate(p.mass.begin(), p.mass.end(), 0.0)), total, 1e-14 * total);
  }
}
