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
  EXPECT_NE(error_of(text, {"profile=huge"}).find("no table [profiles.huge] in the scene (profiles: paper)"),
            std::string::npos);
  EXPECT_NE(error_of(text, {"profile=1"}).find("key 'profile'"), std::string::npos);
}
