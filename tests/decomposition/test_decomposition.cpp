// Decomposition invariants: halo values equal the owners' values, ghost-to-owner
// sums add every deposit exactly once, migration keeps every particle and puts
// it on the rank owning its cell, halo particles are exactly the neighbours'
// particles within the radius.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <algorithm>
#include <random>
#include <set>

#include "decomposition/balance.hpp"
#include "decomposition/decomposition.hpp"
#include "src/core/error.hpp"
#include "tests/common/namespaces.hpp"

namespace {
GridGeometry geometry() {
  return GridGeometry{{16, 12, 20}, 0.05};
}
double value_of(Stagger s, int i, int j, int k) {
  return 1000.0 * int(s) + i + 100.0 * j + 10000.0 * k;
}
}  // namespace

TEST(Decomposition, FillHaloGivesOwnersValues) {
  Decomposition dec(geometry(), 3);
  for (Stagger s : {Stagger::Cell, Stagger::FaceX, Stagger::FaceY, Stagger::FaceZ}) {
    Field f = dec.make_field(s, -1.0);
    for_each(dec.owned(s), [&](int i, int j, int k) { f(i, j, k) = value_of(s, i, j, k); });
    dec.fill_halo(f);
    long long bad = 0;
    for_each(dec.ghosted(s), [&](int i, int j, int k) { bad += f(i, j, k) != value_of(s, i, j, k); });
    EXPECT_EQ(dec.sum(bad), 0) << "stagger " << int(s);
  }
}

TEST(Decomposition, LayerExchangeFillsAndSumsTheInnerGhostLayersOnly) {
  // fill_halo(f, 1): the ghosts within one cell of the owned box (faces,
  // edges and corners of it) take the owners' values, the outer ghost
  // layers keep theirs; sum_halo(f, 1): each owned cell gains the ones its
  // neighbours deposited in their first ghost layer, and nothing else.
  Decomposition dec(geometry(), 3);
  const Box3i own = dec.owned(Stagger::Cell);
  auto inner = [&](int i, int j, int k) {
    const int c[3] = {i, j, k};
    for (int a = 0; a < 3; ++a)
      if (c[a] < own.lo[a] - 1 || c[a] > own.hi[a]) return false;
    return true;
  };
  Field f = dec.make_field(Stagger::Cell, -1.0);
  for_each(own, [&](int i, int j, int k) { f(i, j, k) = value_of(Stagger::Cell, i, j, k); });
  dec.fill_halo(f, 1);
  long long bad = 0;
  for_each(dec.ghosted(Stagger::Cell), [&](int i, int j, int k) {
    const bool in = own.contains(i, j, k) || (inner(i, j, k) && dec.size() > 1);
    bad += f(i, j, k) != (in ? value_of(Stagger::Cell, i, j, k) : -1.0);
  });
  EXPECT_EQ(dec.sum(bad), 0);
  // A unit in every inner ghost cell: the owned total gains one per inner
  // ghost cell of every rank; the ghost values stay.
  Field g = dec.make_field(Stagger::Cell, 0.0);
  long long deposits = 0;
  for_each(dec.ghosted(Stagger::Cell), [&](int i, int j, int k) {
    if (!own.contains(i, j, k) && inner(i, j, k)) {
      g(i, j, k) = 1;
      ++deposits;
    }
  });
  dec.sum_halo(g, 1);
  double owned_sum = 0, ghost_sum = 0;
  for_each(dec.ghosted(Stagger::Cell),
           [&](int i, int j, int k) { (own.contains(i, j, k) ? owned_sum : ghost_sum) += g(i, j, k); });
  EXPECT_EQ(dec.sum(owned_sum), dec.size() > 1 ? static_cast<double>(dec.sum(deposits)) : 0.0);
  EXPECT_EQ(dec.sum(ghost_sum), static_cast<double>(dec.sum(deposits)));
}

TEST(Decomposition, ExchangesInFlightLandAsTheBlockingOnes) {
  // Three exchanges of three staggers in flight at once (a fill of the
  // whole halo, a fill across the faces, a sum), the owned values changed
  // and more deposited after the begins: the fills carry the values as
  // they were at their begin, the sum adds its ghosts to whatever the
  // owned layers hold at finish.
  Decomposition dec(geometry(), 3);
  Field a = dec.make_field(Stagger::Cell, -1.0), b = dec.make_field(Stagger::FaceX, -1.0);
  Field c = dec.make_field(Stagger::FaceY, 1.0);  // a unit deposited everywhere it is held
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) { a(i, j, k) = value_of(Stagger::Cell, i, j, k); });
  for_each(dec.owned(Stagger::FaceX), [&](int i, int j, int k) { b(i, j, k) = value_of(Stagger::FaceX, i, j, k); });
  Field a_ref = a, b_ref = b, c_ref = c;
  dec.fill_halo(a_ref, 3);
  dec.fill_faces(b_ref, 1);
  dec.sum_halo(c_ref, 2);
  decomposition::HaloExchange ea = dec.begin_fill_halo(a, 3);
  decomposition::HaloExchange eb = dec.begin_fill_faces(b, 1);
  decomposition::HaloExchange ec = dec.begin_sum_halo(c, 2);
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) { a(i, j, k) = -7; });
  ea.progress();
  for_each(dec.owned(Stagger::FaceX), [&](int i, int j, int k) { b(i, j, k) = -7; });
  for_each(dec.owned(Stagger::FaceY), [&](int i, int j, int k) { c(i, j, k) += 2; });
  eb.progress();
  ec.finish();
  eb.finish();
  ea.finish();
  ea.finish();  // a second finish does nothing
  long long bad = 0;
  for_each(dec.ghosted(Stagger::Cell), [&](int i, int j, int k) {
    if (!dec.owned(Stagger::Cell).contains(i, j, k)) bad += a(i, j, k) != a_ref(i, j, k);
  });
  for_each(dec.ghosted(Stagger::FaceX), [&](int i, int j, int k) {
    if (!dec.owned(Stagger::FaceX).contains(i, j, k)) bad += b(i, j, k) != b_ref(i, j, k);
  });
  // Small integers: exact. The owned values gained the 2 of this rank.
  for_each(dec.ghosted(Stagger::FaceY), [&](int i, int j, int k) {
    const bool own = dec.owned(Stagger::FaceY).contains(i, j, k);
    bad += c(i, j, k) != c_ref(i, j, k) + (own ? 2 : 0);
  });
  EXPECT_EQ(dec.sum(bad), 0);
}

TEST(Decomposition, OwnedBoxesTileTheGrid) {
  Decomposition dec(geometry(), 3);
  const Index3 n = geometry().cells;
  const long long faces[4] = {1LL * n[0] * n[1] * n[2], 1LL * (n[0] + 1) * n[1] * n[2], 1LL * n[0] * (n[1] + 1) * n[2],
                              1LL * n[0] * n[1] * (n[2] + 1)};
  for (int s = 0; s < 4; ++s) EXPECT_EQ(dec.sum(dec.owned(Stagger(s)).volume()), faces[s]);
  // Every field holds the full halo (3 layers) toward each neighbour and
  // nothing past the walls.
  for (int s = 0; s < 4; ++s)
    for (int a = 0; a < 3; ++a) {
      const Box3i own = dec.owned(Stagger(s)), held = dec.ghosted(Stagger(s));
      const int points = n[a] + (s == a + 1 ? 1 : 0);
      EXPECT_EQ(held.lo[a], std::max(0, own.lo[a] - 3)) << "stagger " << s << " axis " << a;
      EXPECT_EQ(held.hi[a], std::min(points, own.hi[a] + 3)) << "stagger " << s << " axis " << a;
    }
}

TEST(Decomposition, AllgatherWithKnownCountsIsTheAllgather) {
  // Rank r sends r + 1 bytes of value r (rank 0 one byte): with the counts
  // given, the result must be the same bytes in rank order as the gather
  // that exchanges the counts itself; counts that do not match this rank's
  // bytes are a logic error (caught before any message, on every rank).
  Decomposition dec(geometry(), 3);
  const std::vector<char> mine(static_cast<size_t>(dec.rank() + 1), static_cast<char>(dec.rank()));
  std::vector<int> counts(static_cast<size_t>(dec.size()));
  for (int r = 0; r < dec.size(); ++r) counts[static_cast<size_t>(r)] = r + 1;
  const std::vector<char> all = dec.allgather(mine, counts);
  EXPECT_EQ(all, dec.allgather(mine));
  ASSERT_EQ(all.size(), static_cast<size_t>(dec.size() * (dec.size() + 1) / 2));
  size_t at = 0;
  for (int r = 0; r < dec.size(); ++r)
    for (int b = 0; b <= r; ++b) EXPECT_EQ(all[at++], static_cast<char>(r));
  std::vector<int> wrong = counts;
  wrong[static_cast<size_t>(dec.rank())] += 1;
  EXPECT_THROW(dec.allgather(mine, wrong), std::logic_error);
  EXPECT_THROW(dec.allgather(mine, std::vector<int>(counts.size() + 1, 1)), std::logic_error);
}

TEST(Decomposition, SumHaloAddsEachDepositOnce) {
  Decomposition dec(geometry(), 2);
  for (Stagger s : {Stagger::Cell, Stagger::FaceX, Stagger::FaceY, Stagger::FaceZ}) {
    Field f = dec.make_field(s, 1.0);  // one unit deposited at every index a rank holds
    dec.sum_halo(f);
    double owned_sum = 0;
    for_each(dec.owned(s), [&](int i, int j, int k) { owned_sum += f(i, j, k); });
    // Integers below 2^53: the sums are exact.
    EXPECT_EQ(dec.sum(owned_sum), static_cast<double>(dec.sum(dec.ghosted(s).volume())));
    long long bad = 0;  // ghosts were refreshed with the owners' totals
    Field g = f;
    dec.fill_halo(g);
    for (size_t m = 0; m < f.size(); ++m) bad += f.data()[m] != g.data()[m];
    EXPECT_EQ(dec.sum(bad), 0);
  }
}

TEST(Decomposition, MigrationKeepsParticlesAndOwnership) {
  Decomposition dec(geometry(), 2);
  const Vec3 L = geometry().size();
  const double dx = geometry().dx;
  Particles p;
  std::mt19937_64 rng(17 + dec.rank());
  const auto [lo, hi] = dec.owned_region(dec.rank());
  std::uniform_real_distribution<double> u(0, 1);
  const int n = 500;
  for (int q = 0; q < n; ++q) {
    Vec3 x;
    for (int a = 0; a < 3; ++a) x[a] = lo[a] + u(rng) * (hi[a] - lo[a]);
    p.push_back(x, {}, 1.0, dec.rank() * 1000000LL + q);
  }
  const particles::Attribute slot = p.add("tag");
  for (size_t q = 0; q < p.size(); ++q) p[slot][q] = static_cast<double>(p.id[q]);
  for (int round = 0; round < 4; ++round) {
    // Move every particle by up to one halo width (the migration assumption).
    for (auto& x : p.position)
      for (int a = 0; a < 3; ++a) x[a] = std::clamp(x[a] + (2 * u(rng) - 1) * 2 * dx, 0.0, L[a] * (1 - 1e-12));
    dec.migrate(p);
    EXPECT_EQ(dec.sum(static_cast<long long>(p.size())), static_cast<long long>(n) * dec.size());
    long long outside = 0, tag_mismatch = 0;
    for (size_t q = 0; q < p.size(); ++q) {
      outside += dec.owner_of_cell(dec.cell_of(p.position[q])) != dec.rank();
      tag_mismatch += p[slot][q] != static_cast<double>(p.id[q]);
    }
    EXPECT_EQ(dec.sum(outside), 0);
    EXPECT_EQ(dec.sum(tag_mismatch), 0);
  }
  // Ids: the set over all ranks is the original set.
  long long idsum = 0, idsq = 0;
  for (auto id : p.id) {
    idsum += id;
    idsq += (id % 7919) * (id % 7919);
  }
  long long e_sum = 0, e_sq = 0;
  for (int r = 0; r < dec.size(); ++r)
    for (int q = 0; q < n; ++q) {
      const long long id = r * 1000000LL + q;
      e_sum += id;
      e_sq += (id % 7919) * (id % 7919);
    }
  EXPECT_EQ(dec.sum(idsum), e_sum);
  EXPECT_EQ(dec.sum(idsq), e_sq);
}

TEST(Particles, PermuteMovesEveryAttributeAndKeepsTheCapacity) {
  // A stable sort's kind of permutation (every index shifted by a few, as
  // after a substep) and a random one: new index n holds old order[n] in
  // every array, the stages' own attributes included, and the reserve that
  // migration keeps as slack is still there.
  std::mt19937_64 rng(5);
  for (const bool shifted : {true, false}) {
    Particles p;
    const size_t n = 1000;
    p.reserve(n + n / 20);
    for (size_t q = 0; q < n; ++q)
      p.push_back({q + 0.1, q + 0.2, q + 0.3}, {q + 0.4, q + 0.5, q + 0.6}, q + 0.7, static_cast<std::int64_t>(q));
    const particles::Attribute tag = p.add("tag"), other = p.add("other", particles::Output::Hidden);
    for (size_t q = 0; q < n; ++q) {
      p[tag][q] = q + 0.8;
      p[other][q] = q + 0.9;
    }
    std::vector<unsigned> order(n);
    for (size_t q = 0; q < n; ++q) order[q] = static_cast<unsigned>(shifted ? (q + 7) % n : q);
    if (!shifted) std::shuffle(order.begin(), order.end(), rng);
    const size_t capacity = p.position.capacity();
    p.permute(order);
    ASSERT_EQ(p.size(), n);
    long long wrong = 0;
    for (size_t q = 0; q < n; ++q) {
      const double o = order[q];
      wrong += p.position[q].x != o + 0.1 || p.position[q].y != o + 0.2 || p.position[q].z != o + 0.3;
      wrong += p.velocity[q].x != o + 0.4 || p.velocity[q].y != o + 0.5 || p.velocity[q].z != o + 0.6;
      wrong += p.mass[q] != o + 0.7 || p.id[q] != static_cast<std::int64_t>(order[q]);
      wrong += p[tag][q] != o + 0.8 || p[other][q] != o + 0.9;
    }
    EXPECT_EQ(wrong, 0);
    EXPECT_GE(p.position.capacity(), capacity);
    EXPECT_GE(p.id.capacity(), capacity);
  }
}

TEST(Decomposition, HaloParticlesAreTheNeighboursWithinRadius) {
  Decomposition dec(geometry(), 2);
  const double radius = 1.5 * geometry().dx;
  const auto [lo, hi] = dec.owned_region(dec.rank());
  Particles p;
  std::mt19937_64 rng(5 + dec.rank());
  std::uniform_real_distribution<double> u(0, 1);
  for (int q = 0; q < 400; ++q) {
    Vec3 x;
    for (int a = 0; a < 3; ++a) x[a] = lo[a] + u(rng) * (hi[a] - lo[a]);
    p.push_back(x, {}, 1.0, dec.rank() * 1000000LL + q);
  }
  const Particles halo = dec.gather_halo_particles(p, radius);
  // Brute force: every rank's particles, filtered by distance to my region.
  std::vector<double> mine(3 * p.size());
  for (size_t q = 0; q < p.size(); ++q)
    for (int a = 0; a < 3; ++a) mine[3 * q + a] = p.position[q][a];
  std::vector<double> all(static_cast<size_t>(3 * 400) * dec.size());
  MPI_Allgather(mine.data(), 3 * 400, MPI_DOUBLE, all.data(), 3 * 400, MPI_DOUBLE, PETSC_COMM_WORLD);
  std::multiset<std::tuple<double, double, double>> expected, got;
  for (int r = 0; r < dec.size(); ++r) {
    if (r == dec.rank()) continue;
    for (int q = 0; q < 400; ++q) {
      const double* x = &all[3 * (static_cast<size_t>(r) * 400 + q)];
      bool in = true;
      for (int a = 0; a < 3; ++a) in = in && x[a] >= lo[a] - radius && x[a] < hi[a] + radius;
      // Only neighbours send (a rank two subdomains away is farther than the radius here).
      if (in) expected.insert({x[0], x[1], x[2]});
    }
  }
  for (const auto& x : halo.position) got.insert({x.x, x.y, x.z});
  EXPECT_EQ(got, expected);
}

namespace {
/// Every rank's particles in a corner of the box (x < 0.3 L, y < 0.5 L,
/// all of z), as the dam break starts: PETSc's even split leaves ranks dry.
Particles corner_block(const Decomposition& dec, int per_rank) {
  const Vec3 L = geometry().size();
  Particles p;
  std::mt19937_64 rng(11 + dec.rank());
  std::uniform_real_distribution<double> u(0, 1);
  for (int q = 0; q < per_rank; ++q)
    p.push_back({0.3 * L.x * u(rng), 0.5 * L.y * u(rng), L.z * u(rng) * (1 - 1e-12)}, {}, 1.0,
                dec.rank() * 1000000LL + q);
  dec.redistribute(p);
  return p;
}
}  // namespace

TEST(Balance, TheSplitEvensTheParticlesAndTheLiquidCells) {
  Decomposition dec(geometry(), 3);
  Particles p = corner_block(dec, 4000);
  Field phi = dec.make_field(Stagger::Cell, 1.0);  // liquid: cells holding a particle
  for (const Vec3& x : p.position) {
    const Index3 c = dec.cell_of(x);
    phi(c[0], c[1], c[2]) = -1;
  }
  const Imbalance before = imbalance(dec, load_of(p, phi));
  // Weights 0: the particles alone decide, so the prediction can be checked
  // against the particles each rank then holds.
  BalanceOptions o;
  o.cell_weight = 0;
  o.box_weight = 0;
  const Split split = balanced_split(dec, p, phi, o);
  Decomposition balanced(geometry(), 3, split.ranges);
  balanced.migrate_far(p);
  Field moved = balanced.make_field(Stagger::Cell, 1.0);
  balanced.remap(dec, phi, moved);
  const Imbalance after = imbalance(balanced, load_of(p, moved));
  long long outside = 0;
  for (const Vec3& x : p.position) outside += balanced.owner_of_cell(balanced.cell_of(x)) != balanced.rank();
  EXPECT_EQ(balanced.sum(outside), 0);
  EXPECT_EQ(balanced.sum(static_cast<long long>(p.size())), 4000LL * dec.size());
  // The prediction comes from the same counts (blocks of one cell at this
  // size: balance_block is 1 for 16x12x20), so it is exact.
  EXPECT_EQ(balance_block(geometry()), 1);
  EXPECT_DOUBLE_EQ(after.particles, split.predicted.particles);
  if (dec.size() == 1) {
    EXPECT_EQ(after.particles, 1.0);
    return;
  }
  // PETSc's split: on 2 ranks along z, which the block spans (even); on 4
  // also along y, and half the ranks are dry.
  if (dec.size() == 4) {
    EXPECT_GE(before.particles, 1.9) << "process grid " << dec.process_grid()[0] << "x" << dec.process_grid()[1] << "x"
                                     << dec.process_grid()[2];
  }
  // A boundary moves by whole cells of about 4000 / 7 particles each (the
  // block is 7 cells wide along x, 6 along y), so 4 ranks along the block
  // get within a cell's worth of particles of their share: 1.15 is the
  // issue's target and holds with room.
  EXPECT_LE(after.particles, 1.15) << split.describe();
  EXPECT_LE(after.liquid_cells, 1.15) << split.describe();
}

TEST(Decomposition, RemapGivesEveryIndexItsValueOnTheNewSplit) {
  Decomposition dec(geometry(), 3);
  // Another split of the same grid: all ranks along z, the first slab thick.
  std::array<std::vector<int>, 3> ranges{{{16}, {12}, {}}};
  int left = 20;
  for (int r = 0; r < dec.size(); ++r) {
    const int w = r + 1 == dec.size() ? left : 4;
    ranges[2].push_back(w);
    left -= w;
  }
  Decomposition other(geometry(), 3, ranges);
  for (Stagger s : {Stagger::Cell, Stagger::FaceX, Stagger::FaceY, Stagger::FaceZ}) {
    Field f = dec.make_field(s, -1.0);
    for_each(dec.owned(s), [&](int i, int j, int k) { f(i, j, k) = value_of(s, i, j, k); });
    Field g = other.make_field(s, -2.0);
    other.remap(dec, f, g);
    long long bad = 0;
    for_each(other.ghosted(s), [&](int i, int j, int k) { bad += g(i, j, k) != value_of(s, i, j, k); });
    EXPECT_EQ(other.sum(bad), 0) << "stagger " << int(s);
  }
}

TEST(Decomposition, AGivenSplitThatDoesNotFitIsAnInputError) {
  // Too few cells along z, and a slab thinner than the halo.
  EXPECT_THROW(Decomposition(geometry(), 3, {{{16}, {12}, {19}}}), core::InputError);
  if (Decomposition(geometry(), 3).size() == 2) {
    EXPECT_THROW(Decomposition(geometry(), 3, {{{16}, {12}, {2, 18}}}), core::InputError);
  }
}
