// The surface stage (paper section 4, step 7): Zhu & Bridson level set on the
// surface grid, flying-edges pieces per rank. A sphere's volume and area, a
// watertight union of the pieces on any number of ranks (open only on domain
// walls), and a one-layer sheet without holes with anisotropic kernels.
#include <gtest/gtest.h>
#include <petscsys.h>
#include <vtkCellArray.h>
#include <vtkIdList.h>
#include <vtkPolyData.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <numeric>

#include "src/sheets/sheets.hpp"
#include "src/sim/simulation.hpp"
#include "src/surface/surface.hpp"
#include "tests/common/namespaces.hpp"
#include "tests/common/test_scene.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;

/// All ranks' triangles with vertices merged by exact coordinates (the pieces
/// must meet on bitwise-equal points, so no tolerance is used).
struct GlobalMesh {
  std::vector<std::array<float, 3>> points;
  std::vector<std::array<int, 3>> triangles;

  /// Edges used by one triangle only.
  std::vector<std::pair<int, int>> boundary_edges() const {
    std::map<std::pair<int, int>, int> use;
    for (const auto& t : triangles)
      for (int c = 0; c < 3; ++c) ++use[std::minmax(t[c], t[(c + 1) % 3])];
    std::vector<std::pair<int, int>> b;
    for (const auto& [e, n] : use)
      if (n == 1) b.push_back(e);
    return b;
  }
  long long edge_count() const {
    std::map<std::pair<int, int>, int> use;
    for (const auto& t : triangles)
      for (int c = 0; c < 3; ++c) ++use[std::minmax(t[c], t[(c + 1) % 3])];
    return static_cast<long long>(use.size());
  }
  int components() const {
    std::vector<int> up(points.size());
    std::iota(up.begin(), up.end(), 0);
    auto find = [&](int a) {
      while (up[a] != a) a = up[a] = up[up[a]];
      return a;
    };
    for (const auto& t : triangles)
      for (int c = 1; c < 3; ++c) up[find(t[c])] = find(t[0]);
    int n = 0;
    std::vector<char> used(points.size(), 0);
    for (const auto& t : triangles)
      for (int c = 0; c < 3; ++c) used[t[c]] = 1;
    for (size_t v = 0; v < points.size(); ++v) n += used[v] && find(static_cast<int>(v)) == static_cast<int>(v);
    return n;
  }
  /// Euler characteristic V - E + F of the used vertices.
  long long euler() const {
    std::vector<char> used(points.size(), 0);
    for (const auto& t : triangles)
      for (int c = 0; c < 3; ++c) used[t[c]] = 1;
    const long long v = std::count(used.begin(), used.end(), 1);
    return v - edge_count() + static_cast<long long>(triangles.size());
  }
  /// Holes through closed components: a closed surface of genus g has
  /// chi = 2 - 2g, so with c components sum g = (2c - chi) / 2.
  long long holes() const { return (2LL * components() - euler()) / 2; }
};

GlobalMesh gather_mesh(vtkPolyData* piece, const Decomposition& dec) {
  std::vector<char> mine;
  vtkNew<vtkIdList> ids;
  vtkCellArray* polys = piece->GetPolys();
  for (polys->InitTraversal(); polys->GetNextCell(ids);) {
    if (ids->GetNumberOfIds() != 3) continue;
    for (int c = 0; c < 3; ++c) {
      double q[3];
      piece->GetPoint(ids->GetId(c), q);
      const float f[3] = {static_cast<float>(q[0]), static_cast<float>(q[1]), static_cast<float>(q[2])};
      const size_t o = mine.size();
      mine.resize(o + sizeof f);
      std::memcpy(mine.data() + o, f, sizeof f);
    }
  }
  const std::vector<char> all = dec.allgather(mine);
  GlobalMesh m;
  std::map<std::array<float, 3>, int> index;
  for (size_t o = 0; o < all.size(); o += 9 * sizeof(float)) {
    std::array<int, 3> t;
    for (int c = 0; c < 3; ++c) {
      std::array<float, 3> f;
      std::memcpy(f.data(), all.data() + o + c * sizeof f, sizeof f);
      const auto [it, fresh] = index.emplace(f, static_cast<int>(m.points.size()));
      if (fresh) m.points.push_back(f);
      t[c] = it->second;
    }
    m.triangles.push_back(t);
  }
  return m;
}

// A 1 m box of 32^3 FLIP cells: d0 = 1/64 m, surface factor 2 (the default):
// surface cells of 1/64 m; the ball has radius 0.25 m = 16 surface cells.
// Centred on the box centre it lies across the subdomain corners of every
// process grid of 2 and 4 ranks.
Scene ball_scene(const std::string& top = "effects = [\"surface\"]") {
  return test::scene_from_text("name = \"ball\"\n" + top +
                               "\n[domain]\nsize = [1.0, 1.0, 1.0]\ncells = [32, 32, 32]\n"
                               "[[fluid.sphere]]\ncenter = [0.5, 0.5, 0.5]\nradius = 0.25\n");
}

}  // namespace

TEST(Surface, SphereVolumeAndAreaWithinTwoPercent) {
  const Scene scene = ball_scene();
  Decomposition dec(scene.grid, Registry::standard().halo(scene));
  Simulation sim(scene, dec);
  sim.frame();
  const SurfaceMeasures& m = sim.find<SurfaceStage>()->measures();
  const double R = 0.25, V = 4.0 / 3.0 * kPi * R * R * R, A = 4 * kPi * R * R;
  // The requirement: 2% at the default resolution (factor 2, 16 surface
  // cells per radius). Measured: volume +0.45%, area +1.6% (marching-cubes
  // facets overestimate a sphere's area at this resolution).
  EXPECT_NEAR(m.volume / V, 1.0, 0.02) << "volume " << m.volume << " against " << V;
  EXPECT_NEAR(m.area / A, 1.0, 0.02) << "area " << m.area << " against " << A;
  EXPECT_GT(m.triangles, 1000);
  if (dec.rank() == 0) std::printf("ball: volume %.5f, area %.5f of the analytic values\n", m.volume / V, m.area / A);
}

TEST(Surface, PiecesFormAClosedSurfaceAcrossSubdomainCorners) {
  const Scene scene = ball_scene();
  Decomposition dec(scene.grid, Registry::standard().halo(scene));
  Simulation sim(scene, dec);
  sim.frame();
  const GlobalMesh g = gather_mesh(sim.find<SurfaceStage>()->mesh(), dec);
  ASSERT_GT(g.triangles.size(), 1000u);
  // Away from the walls the union is closed: every edge has two triangles,
  // one connected sphere (chi = 2).
  EXPECT_EQ(g.boundary_edges().size(), 0u);
  EXPECT_EQ(g.components(), 1);
  EXPECT_EQ(g.euler(), 2);
}

TEST(Surface, OpenOnlyOnDomainWalls) {
  // A block in the corner touching three walls (x = 0, y = 0, z = 0) and the
  // far z wall: the boundary edges all lie in wall planes, and the volume
  // closed by the wall patches is the block's.
  const Scene scene =
      test::scene_from_text(test::box_scene_text("corner", 32, "[0.375, 0.5, 1.0]", "effects = [\"surface\"]"));
  Decomposition dec(scene.grid, Registry::standard().halo(scene));
  Simulation sim(scene, dec);
  sim.frame();
  const GlobalMesh g = gather_mesh(sim.find<SurfaceStage>()->mesh(), dec);
  const auto boundary = g.boundary_edges();
  EXPECT_GT(boundary.size(), 0u);
  long long off_wall = 0;
  auto on_wall = [](const std::array<float, 3>& p, int a) { return p[a] == 0.0f || p[a] == 1.0f; };
  for (const auto& [a, b] : boundary) {
    bool shared_wall = false;
    for (int ax = 0; ax < 3; ++ax) shared_wall = shared_wall || (on_wall(g.points[a], ax) && on_wall(g.points[b], ax));
    off_wall += !shared_wall;
  }
  EXPECT_EQ(off_wall, 0);
  const SurfaceMeasures& m = sim.find<SurfaceStage>()->measures();
  // 2%: the same accuracy as the sphere's (flat faces; the rounded free edge
  // loses a little).
  EXPECT_NEAR(m.volume / (0.375 * 0.5 * 1.0), 1.0, 0.02);
  // Free faces: x = 0.375 (0.5 x 1) and y = 0.5 (0.375 x 1).
  EXPECT_NEAR(m.area / (0.5 + 0.375), 1.0, 0.02);
}

namespace {
/// A square sheet one particle thick in the plane y = 0.5, in-plane spacing
/// `spacing` (units of d0) jittered by up to +-jitter d0 in every direction
/// (reproducibly, by the particle's index).
Particles sheet(const Decomposition& dec, int n, double d0, double spacing, double jitter, double mass) {
  Particles p;
  auto hash = [](std::uint64_t k) {
    k ^= k >> 33;
    k *= 0xff51afd7ed558ccdULL;
    k ^= k >> 33;
    k *= 0xc4ceb9fe1a85ec53ULL;
    k ^= k >> 33;
    return static_cast<double>(k >> 11) / 9007199254740992.0 * 2 - 1;  // [-1, 1)
  };
  for (int k = 0; k < n; ++k)
    for (int i = 0; i < n; ++i) {
      const std::uint64_t id = static_cast<std::uint64_t>(i) + static_cast<std::uint64_t>(n) * k;
      const Vec3 x{0.3 + i * spacing * d0 + jitter * d0 * hash(3 * id), 0.5 + jitter * d0 * hash(3 * id + 1),
                   0.3 + k * spacing * d0 + jitter * d0 * hash(3 * id + 2)};
      if (dec.owns(x)) p.push_back(x, {}, mass, static_cast<std::int64_t>(id));
    }
  return p;
}
}  // namespace

TEST(Surface, OneLayerSheetHasNoHolesWithAnisotropicKernels) {
  // The sheet of a stretched film: one layer, in-plane spacing 2 d0 (the
  // sheet stage inserts only from alpha3 = 0.8 d0 .. alpha4 = 3.5 d0 gaps
  // with an empty midpoint, so such sheets persist), jittered by 0.25 d0.
  // The anisotropic kernels take their shape from the neighbourhood
  // covariance (Eq. 1-2) of the particles. (Measured: closed up to 2.5 d0
  // spacing at this jitter; isotropic kernels tear from 2 d0, or from 1.5 d0
  // with 0.5 d0 jitter.) The sheet stage runs first, as in a run: it must
  // leave the sheet as it is.
  const Scene scene = test::scene_from_text(test::box_scene_text("sheet", 32, "[0.05, 0.05, 0.05]",
                                                                 "effects = [\"thin_sheets\", \"surface\"]",
                                                                 "[surface]\nanisotropic = true\n"));
  Decomposition dec(scene.grid, Registry::standard().halo(scene));
  const double d0 = scene.constants.d0, m0 = scene.constants.m0();
  const int n = 16;  // 16 x 16 particles over 32 d0 = 0.5 m
  Particles p = sheet(dec, n, d0, 2.0, 0.25, m0);
  SheetStage sheets = test::sheet_stage(scene, dec, p);
  const SurfaceParams& params = scene.params<SurfaceParams>("surface");
  SurfaceStage aniso(params, scene.constants, dec, p);
  sheets.pass(p, true);
  EXPECT_EQ(dec.sum(static_cast<long long>(p.size())), static_cast<long long>(n) * n)
      << "the sheet stage inserted or removed";
  aniso.reconstruct(p);
  const GlobalMesh g = gather_mesh(aniso.mesh(), dec);
  ASSERT_GT(g.triangles.size(), 100u);
  EXPECT_EQ(g.boundary_edges().size(), 0u);
  EXPECT_EQ(g.components(), 1);
  EXPECT_EQ(g.holes(), 0) << "chi " << g.euler();

  // The isotropic kernels on the same particles tear the sheet: the test
  // case needs the anisotropic option (76 holes measured).
  SurfaceParams iso_params = params;
  iso_params.anisotropic = false;
  SurfaceStage iso(iso_params, scene.constants, dec, p);
  iso.reconstruct(p);
  const GlobalMesh gi = gather_mesh(iso.mesh(), dec);
  EXPECT_GT(gi.holes(), 0);
  if (dec.rank() == 0)
    std::printf(
        "one-layer sheet: anisotropic chi %lld, %d components, %lld holes; isotropic chi %lld, %d "
        "components, %lld holes\n",
        g.euler(), g.components(), g.holes(), gi.euler(), gi.components(), gi.holes());
}

TEST(Surface, SmallAirPocketsGoLargeOnesStay) {
  // A block of the seeded lattice with two holes well inside it: a 2x2x2
  // cube of particles missing (the mesh encloses 0.23 d0^3 of air there, less
  // than one particle's volume: below the particles' resolution; one missing
  // particle leaves no pocket at all) and a 3x3x3 one (13.3 d0^3 enclosed, an
  // air pocket the particles do resolve). With min_void = 1 d0^3 the first
  // goes and the second stays, counted; with min_void = 0 both stay. (The
  // holes sit inside one rank's piece on 1, 2 and 4 ranks: a pocket that
  // crosses pieces is open in each and neither counted nor removed.)
  const Scene scene =
      test::scene_from_text(test::box_scene_text("pocket", 32, "[0.01, 0.01, 0.01]", "effects = [\"surface\"]"));
  Decomposition dec(scene.grid, Registry::standard().halo(scene));
  const double d0 = scene.constants.d0;
  Particles p;
  const Vec3 lo{0.05 + 0.5 * d0, 0.05 + 0.5 * d0, 0.05 + 0.5 * d0};
  const int n = 24;
  std::int64_t id = 0;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i, ++id) {
        const bool small = i >= 5 && i < 7 && j >= 11 && j < 13 && k >= 5 && k < 7;
        const bool large = i >= 16 && i < 19 && j >= 11 && j < 14 && k >= 5 && k < 8;
        const Vec3 x = lo + d0 * Vec3{double(i), double(j), double(k)};
        if (!small && !large && dec.owns(x)) p.push_back(x, {}, scene.constants.m0(), id);
      }
  auto run = [&](double min_void, long long& voids, long long& removed) {
    SurfaceParams q = scene.params<SurfaceParams>("surface");
    q.min_void = min_void;
    q.anisotropic = false;
    Particles copy = p;
    SurfaceStage st(q, scene.constants, dec, copy);
    st.reconstruct(copy);
    voids = st.voids();
    removed = st.voids_removed();
  };
  long long voids = 0, removed = 0;
  run(1.0, voids, removed);
  EXPECT_EQ(voids, 1) << "the 27 d0^3 pocket stays";
  EXPECT_GE(removed, 1) << "the one-particle gap goes";
  long long voids0 = 0, removed0 = 0;
  run(0.0, voids0, removed0);
  EXPECT_GE(voids0, 2);
  EXPECT_EQ(removed0, 0);
  if (dec.rank() == 0)
    std::printf("air pockets: min_void 1: %lld kept, %lld removed; min_void 0: %lld kept\n", voids, removed, voids0);
}
