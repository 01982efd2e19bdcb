// The volume correction (pressure/volume.hpp, docs/volume.md): the density
// of the seeded lattice is the rest density in every cell it fills, walls
// included; a compressed block expands toward the rest density, a hole in
// the bulk fills, the mass stays and no particle enters a wall.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <algorithm>
#include <cmath>

#include "src/flip/stages.hpp"
#include "src/pressure/volume.hpp"
#include "tests/common/namespaces.hpp"
#include "tests/common/test_scene.hpp"

namespace {

/// A state on a 16^3 box (d0 = 1/32 m) with the particles given; the
/// liquid cells computed as the pipeline does.
struct Tank {
  Scene scene;
  Decomposition dec;
  stage::FluidState state;
  explicit Tank(const std::string& extra = "")
      : scene(test::scene_from_text(test::box_scene_text("vol", 16, "[0.25, 0.25, 0.25]", "", extra))),
        dec(scene.grid, Registry::standard().halo(scene)),
        state(dec, scene.constants, SolidGeometry(scene.solids, scene.grid, false)) {}
  /// The lattice lo + spacing (i, j, k) of n^3 points, this rank's part, mass m0.
  void lattice(const Vec3& lo, int n, double spacing, bool (*skip)(int, int, int) = nullptr) {
    std::int64_t id = 0;
    for (int k = 0; k < n; ++k)
      for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i, ++id) {
          const Vec3 x = lo + spacing * Vec3{double(i), double(j), double(k)};
          if ((!skip || !skip(i, j, k)) && dec.owns(x)) state.particles.push_back(x, {}, scene.constants.m0(), id);
        }
  }
  void liquid() { flip::LiquidStage(flip::distance_radii(scene.flip, scene.constants.d0), false).run(state); }
  /// Largest |rho - 1| over the cells the error counts (its own definition), all ranks.
  double worst(const VolumeStage& v) {
    Field e = dec.make_field(Stagger::Cell, 0.0);
    v.density(state, e);
    v.error(state, e);  // in place
    double w = 0;
    for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) { w = std::max(w, std::abs(e(i, j, k))); });
    return dec.max(w);
  }
  double mass() {
    double m = 0;
    for (double x : state.particles.mass) m += x;
    return dec.sum(m);
  }
};

}  // namespace

TEST(Volume, SeededLatticeHasRestDensityAtTheWalls) {
  // The seeded block in the corner of the box, against three walls: every
  // cell of its interior and of its wall layer has density 1 exactly (the
  // trilinear deposits are a partition of unity, and the lattice's mirror
  // image beyond a wall puts back what a wall cell would miss).
  Tank s;
  const double d0 = s.scene.constants.d0;
  s.lattice({0.5 * d0, 0.5 * d0, 0.5 * d0}, 16, d0);  // 8 cells a side
  s.liquid();
  VolumeStage v(VolumeParams{}, s.dec);
  Field rho = s.dec.make_field(Stagger::Cell, 0.0);
  v.density(s.state, rho);
  double worst = 0;
  long long cells = 0;
  for_each(s.dec.owned(Stagger::Cell), [&](int i, int j, int k) {
    if (i > 6 || j > 6 || k > 6) return;  // the block's cells but its free faces' layer
    worst = std::max(worst, std::abs(rho(i, j, k) - 1));
    ++cells;
  });
  worst = s.dec.max(worst);
  EXPECT_EQ(s.dec.sum(cells), 7 * 7 * 7);
  EXPECT_LT(worst, 1e-12);  // sums of 8 products of exact binary fractions: round-off
}

TEST(Volume, CompressedBlockExpandsAndHoleFills) {
  // A block packed 10% closer than the seed (density 1.37) in a closed box
  // without gravity, and a lattice with a 2x2x2 hole in its bulk: each
  // correction lowers the largest density error, and after ten it is below
  // 5% of the start (each correction solves the linearised error away, but
  // moves a particle by at most 0.25 dx: measured 0.6% and 0.8%); the mass is
  // unchanged to round-off and no particle has left the domain.
  for (int which = 0; which < 2; ++which) {
    Tank s("[physics]\ngravity = [0.0, 0.0, 0.0]\n[volume]\nevery = 1\ntolerance = 0.0\n");
    const double d0 = s.scene.constants.d0;
    if (which == 0)
      s.lattice({0.5 * d0, 0.5 * d0, 0.5 * d0}, 16, 0.9 * d0);
    else
      s.lattice({0.5 * d0, 0.5 * d0, 0.5 * d0}, 16, d0,
                [](int i, int j, int k) { return i >= 7 && i < 9 && j >= 7 && j < 9 && k >= 7 && k < 9; });
    VolumeStage v(s.scene.params<VolumeParams>("volume"), s.dec);
    s.liquid();
    const double m0 = s.mass(), e0 = s.worst(v);
    double e = e0;
    for (int it = 0; it < 10; ++it) {
      s.liquid();
      v.run(s.state);
      s.dec.migrate(s.state.particles);
      s.liquid();
      const double now = s.worst(v);
      EXPECT_LT(now, e * (1 + 1e-9)) << "case " << which << " correction " << it;
      e = now;
    }
    EXPECT_LT(e, 0.05 * e0) << "case " << which;
    EXPECT_NEAR(s.mass(), m0, 1e-13 * m0);
    long long outside = 0;
    const Vec3 L = s.scene.grid.size();
    for (const Vec3& x : s.state.particles.position)
      outside += x.x < 0 || x.y < 0 || x.z < 0 || x.x >= L.x || x.y >= L.y || x.z >= L.z;
    EXPECT_EQ(s.dec.sum(outside), 0);
    if (s.dec.rank() == 0)
      std::printf("volume case %d: largest density error %.3f -> %.3f after 10 corrections\n", which, e0, e);
  }
}
