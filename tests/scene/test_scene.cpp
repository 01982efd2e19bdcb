// Scene loading: keys, defaults, overrides and the error messages of bad input.
#include "tests/common/test_scene.hpp"

#include <gtest/gtest.h>
#include <petscsys.h>

#include "tests/common/namespaces.hpp"

using ghostflip::test::scene_from_text;
using scene::Scene;

namespace {
const char* kMinimal = R"(
name = "t"
[domain]
size = [1.0, 0.5, 1.0]
cells = [8, 4, 8]
[[fluid.block]]
min = [0.0, 0.0, 0.0]
max = [0.5, 0.25, 1.0]
)";

std::string error_of(const std::string& text, const std::vector<std::string>& o = {}) {
  try {
    scene_from_text(text, o);
  } catch (const core::InputError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Scene, DefaultsAndGeometry) {
  const Scene s = scene_from_text(kMinimal);
  EXPECT_EQ(s.name, "t");
  EXPECT_DOUBLE_EQ(s.grid.dx, 0.125);
  EXPECT_EQ(s.grid.cells[1], 4);
  EXPECT_DOUBLE_EQ(s.flip.flip_ratio, 0.95);
  EXPECT_EQ(s.flip.kernel, transfer::Kernel::Trilinear);
  EXPECT_EQ(s.output.folder, "out/t");
  ASSERT_EQ(s.fluid.blocks.size(), 1u);
  EXPECT_DOUBLE_EQ(s.fluid.blocks[0].hi.x, 0.5);
}

TEST(Scene, OverridesByDottedPath) {
  const Scene s = scene_from_text(kMinimal, {"time.end=0.25", "flip.kernel=sharp", "domain.cells=[16,8,16]",
                                             "output.folder=/tmp/x", "flip.flip_ratio=1"});
  EXPECT_DOUBLE_EQ(s.time.end, 0.25);
  EXPECT_EQ(s.flip.kernel, transfer::Kernel::Sharp);
  EXPECT_DOUBLE_EQ(s.grid.dx, 0.0625);
  EXPECT_EQ(s.output.folder, "/tmp/x");
  EXPECT_DOUBLE_EQ(s.flip.flip_ratio, 1.0);
  EXPECT_NE(s.resolved.find("sharp"), std::string::npos);  // the resolved scene is stored
}

TEST(Scene, TheFastestParticlesBoundFollowsCflUnlessSet) {
  // time.substep_cfl defaults to cfl: from a scene, and in parameters built
  // in code where only cfl was raised (a bound of 1 cell there would take
  // three times the substeps at cfl 3 and sub-cycle nothing).
  scene::TimeParams t;
  t.cfl = 3;
  EXPECT_EQ(t.substep_bound(), 3.0);
  t.substep_cfl = 4.5;
  EXPECT_EQ(t.substep_bound(), 4.5);
  EXPECT_EQ(scene_from_text(kMinimal, {"time.cfl=3"}).time.substep_bound(), 3.0);
  EXPECT_EQ(scene_from_text(kMinimal, {"time.cfl=3", "time.substep_cfl=4.5"}).time.substep_bound(), 4.5);
}

TEST(Scene, ErrorsNameTheKey) {
  EXPECT_NE(error_of(kMinimal, {"time.cfl=-1"}).find("key 'time.cfl'"), std::string::npos);
  EXPECT_NE(error_of(kMinimal, {"time.cfl=\"fast\""}).find("expected a number"), std::string::npos);
  EXPECT_NE(error_of(kMinimal, {"flip.kernel=cubic"}).find("\"trilinear\""), std::string::npos);
  EXPECT_NE(error_of(kMinimal, {"flip.colour=1"}).find("unknown key 'flip.colour'"), std::string::npos);
  EXPECT_NE(error_of(kMinimal, {"domain.cells=[8,8,8]"}).find("cubic"), std::string::npos);
  EXPECT_NE(
      error_of(std::string(kMinimal) + "[[fluid.sphere]]\ncenter=[0.5,0.25,0.5]\nradius=0.4\n").find("fluid.sphere[0]"),
      std::string::npos);
  EXPECT_NE(error_of("name = \"x\"\n").find("key 'domain'"), std::string::npos);
  EXPECT_NE(error_of("name = \n").find("not valid TOML"), std::string::npos);
  EXPECT_NE(error_of(kMinimal, {"noequals"}).find("expected key=value"), std::string::npos);
}

TEST(Scene, ProfilesReplaceKeysAndOverridesWin) {
  const std::string text = std::string(kMinimal) +
                           "[time]\nend = 2.0\n[profiles.paper.domain]\ncells = [32, 16, 32]\n"
                           "[profiles.paper.time]\nfps = 60.0\n";
  const Scene plain = scene_from_text(text);
  EXPECT_DOUBLE_EQ(plain.grid.dx, 0.125);  // no profile named: the scene as written
  EXPECT_EQ(plain.profile, "");
  const Scene paper = scene_from_text(text, {"profile=paper"});
  EXPECT_DOUBLE_EQ(paper.grid.dx, 1.0 / 32);  // the profile's cells
  EXPECT_DOUBLE_EQ(paper.time.fps, 60.0);     // merged into [time] ...
  EXPECT_DOUBLE_EQ(paper.time.end, 2.0);      // ... whose other keys stay
  EXPECT_EQ(paper.profile, "paper");
  const Scene both = scene_from_text(text, {"profile=paper", "domain.cells=[16,8,16]"});
  EXPECT_DOUBLE_EQ(both.grid.dx, 1.0 / 16);  // the command line wins over the profile
  const Scene in_file = scene_from_text("profile = \"paper\"\n" + text);
  EXPECT_DOUBLE_EQ(in_file.grid.dx, 1.0 / 32);
  EXPECT_NE(error_of(text, {"profile=huge"})
                .find("no table [profiles.huge] in the scene and no built-in profile of that name (profiles: paper, "
                      "draft, production, reference)"),
            std::string::npos);
  EXPECT_NE(error_of(text, {"profile=1"}).find("key 'profile'"), std::string::npos);
}

TEST(Scene, BuiltInPresetsApplyToEveryScene) {
  // profile=draft|production|reference without a table of that name in the
  // file (docs/accuracy.md chose their values); a file's own table wins.
  const Scene draft = scene_from_text(kMinimal, {"profile=draft"});
  EXPECT_DOUBLE_EQ(draft.time.cfl, 2.0);
  EXPECT_DOUBLE_EQ(draft.time.max_dt, 0.012);
  const Scene reference = scene_from_text(kMinimal, {"profile=reference"});
  EXPECT_DOUBLE_EQ(reference.time.cfl, 0.5);
  EXPECT_DOUBLE_EQ(reference.flip.flip_ratio, 0.99);
  const Scene own = scene_from_text(std::string(kMinimal) + "[profiles.draft.time]\ncfl = 3.0\n", {"profile=draft"});
  EXPECT_DOUBLE_EQ(own.time.cfl, 3.0);
  EXPECT_DOUBLE_EQ(own.time.max_dt, 0.006);  // the file's draft has no max_dt: the default stays
  const Scene command_line = scene_from_text(kMinimal, {"profile=draft", "time.cfl=1.5"});
  EXPECT_DOUBLE_EQ(command_line.time.cfl, 1.5);
}

TEST(Scene, Table1DefaultsAreThePapers) {
  // Paper Table 1, as a scene that names the paper's effects gets them when
  // it sets none of the keys (and as the parameter structs start).
  const Scene s = scene_from_text("effects = [\"thin_sheets\", \"ghost_mass\"]\n" + std::string(kMinimal));
  const auto& sp = s.params<sheets::SheetParams>("thin_sheets");
  const sheets::SheetParams plain;
  for (const sheets::SheetParams* q : {&sp, &plain}) {
    EXPECT_EQ(q->alpha1, 4.0);  // density radius scale (Eq. 1-3, 11)
    EXPECT_EQ(q->alpha2, 0.2);  // thin sheet rate (sigma3 <= alpha2 sigma1)
    EXPECT_EQ(q->alpha3, 0.8);  // minimum insertion distance (Eq. 5, 6)
    EXPECT_EQ(q->alpha4, 3.5);  // maximum insertion distance (Eq. 5)
    EXPECT_EQ(q->alpha6, 0.2);  // maximum thin particle density (Eq. 13)
    EXPECT_EQ(q->alpha7, 0.2);  // thin particle distance (Eq. 14)
  }
  // alpha5, velocity radius scale: the W_sharp radius of Eq. 10/12 and the
  // ghost density radius of Eq. 15.
  EXPECT_EQ(s.flip.sharp_radius, 1.0);
  EXPECT_EQ(flip::FlipParams{}.sharp_radius, 1.0);
  // Delta t = 0.006 s. The code takes adaptive substeps, dt = min(max_dt,
  // cfl dx / speed): the paper's time step is the largest one, not a fixed
  // one, so that a fast flow on a fine grid stays within the CFL limit.
  EXPECT_EQ(s.time.max_dt, 0.006);
  EXPECT_EQ(scene::TimeParams{}.max_dt, 0.006);
  // Not in Table 1 but in the equations it parameterises, where the code's
  // default departs from the paper and a key restores the paper's reading:
  // P2G's kernel is trilinear (Eq. 10 uses W_sharp: flip.kernel = "sharp"),
  // and an inserted particle goes when Eq. 13 or Eq. 14 holds (the paper's
  // text says both "either" and "and": sheets.removal = "both";
  // docs/sheets.md gives the reason).
  EXPECT_EQ(s.flip.kernel, transfer::Kernel::Trilinear);
  EXPECT_FALSE(sp.removal_both);
}
