// The stage contract (docs/architecture.md): a stage of one's own, added to
// the registry, gets its TOML table, its column in stats.csv and the
// progress line, its particle attribute in the frames and its item in the
// pipeline line without a change to the driver or the writers; a scene that
// does not name it has none of these. The example is the one the
// architecture document shows.
#include <gtest/gtest.h>
#include <petscsys.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "src/io/output.hpp"
#include "src/sim/simulation.hpp"
#include "tests/common/namespaces.hpp"
#include "tests/common/test_scene.hpp"

namespace {

// --- the example stage of docs/architecture.md ---
struct AboveParams : stage::StageParams {
  double height = 0.25;  ///< m
};

/// Effect "above": marks the particles above a height and counts them.
class AboveStage : public stage::Stage {
 public:
  AboveStage(const AboveParams& p, stage::FluidState& s) : height_(p.height), flag_(s.particles.add("above")) {}
  std::string name() const override { return "above"; }
  std::string describe() const override { return "above (height " + std::to_string(height_) + " m)"; }
  void run(stage::FluidState& s) override {
    core::Phase ph(event_);
    auto& flag = s.particles[flag_];
    for (size_t i = 0; i < s.particles.size(); ++i) flag[i] = s.particles.position[i].y > height_ ? 1.0 : 0.0;
  }
  std::vector<stage::Column> columns() const override { return {{"above_count", "count", "", 12}}; }
  std::vector<double> values(const stage::FluidState& s) override {
    long long n = 0;
    for (const double f : s.particles[flag_]) n += f != 0;
    return {static_cast<double>(s.dec.sum(n))};
  }

 private:
  double height_;
  particles::Attribute flag_;
  core::Event event_{"gfAbove"};
};

sim::Entry above_entry() {
  sim::Entry e;
  e.spec.name = "above";
  e.spec.effect = true;
  e.spec.summary = "marks the particles above a height";
  e.spec.table = "above";
  e.spec.parse = [](const config::Table* t, const scene::ParseContext&) {
    auto p = std::make_shared<AboveParams>();
    if (t) p->height = t->number("height", p->height, {0, 1e3}, "the height (m)");
    return p;
  };
  e.make = [](const scene::Scene& s, stage::FluidState& st) {
    return std::make_unique<AboveStage>(s.params<AboveParams>("above"), st);
  };
  return e;
}
// --- end of the example ---

std::string read(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

/// Runs `frames` frames of the 16^3 dam break with the registry, writing to
/// folder; returns (stats.csv, the particle XDMF, the count of particles above
/// 0.25 m at the end, counted here).
struct Outcome {
  std::string stats, xdmf, pipeline;
  long long above = 0;
};
Outcome run(const sim::Registry& reg, const std::vector<std::string>& overrides, const std::string& folder) {
  std::vector<std::string> o = overrides;
  o.push_back("output.folder=" + folder);
  const Scene s =
      test::scene_from_text(test::box_scene_text("pipe", 16, "[0.25, 0.5, 1.0]", "", "[time]\nend = 0.1\n"), o, reg);
  Decomposition dec(s.grid, reg.halo(s));
  Simulation sim(s, dec, reg);
  io::Output out(s, dec, sim);
  out.frame(sim, 0, 2, 0, 0, 0);
  for (int f = 1; f <= 2; ++f) {
    while (sim.time() < f * 0.05 - 1e-12) sim.step(std::min(sim.stable_dt(), f * 0.05 - sim.time()));
    out.frame(sim, f, 2, 1, 0, 0);
  }
  Outcome r;
  r.pipeline = sim.pipeline();
  for (const Vec3& x : sim.particles().position) r.above += x.y > 0.3;
  r.above = dec.sum(r.above);
  dec.barrier();
  r.stats = read(folder + "/stats.csv");
  r.xdmf = read(folder + "/pipe.xmf");
  return r;
}

}  // namespace

TEST(Pipeline, ExampleStageAppearsEverywhereWithoutDriverChanges) {
  const sim::Registry reg = Registry::standard().with(above_entry(), "migration");
  const std::string folder = "/tmp/ghostflip_test_pipeline";
  const Outcome r = run(reg, {"effects=[\"above\"]", "above.height=0.3"}, folder);
  EXPECT_NE(r.pipeline.find("migrate, above (height 0.3"), std::string::npos) << r.pipeline;
  // Its column, after the core ones, with the value of the last frame.
  const size_t h0 = r.stats.find('\n') + 1, h1 = r.stats.find('\n', h0);
  const std::string header = r.stats.substr(h0, h1 - h0);
  EXPECT_NE(header.find(",pressure_iterations,"), std::string::npos) << header;
  EXPECT_TRUE(header.ends_with(",above_count")) << header;
  const std::string last = r.stats.substr(r.stats.rfind('\n', r.stats.size() - 2) + 1);
  EXPECT_EQ(std::stoll(last.substr(last.rfind(',') + 1)), r.above) << last;
  EXPECT_GT(r.above, 0);
  // Its attribute in the frames (the XDMF lists what the HDF5 file holds).
  EXPECT_NE(r.xdmf.find("<Attribute Name=\"above\""), std::string::npos);
  // Its key in the help, and its table validated as any other.
  EXPECT_NE(scene::keys_help(reg.specs()).find("above.height"), std::string::npos);
  EXPECT_THROW(test::scene_from_text(test::box_scene_text("pipe", 16, "[0.25, 0.5, 1.0]", "effects = [\"above\"]"),
                                     {"above.height=-1"}, reg),
               core::InputError);
}

TEST(Pipeline, UnnamedStageLeavesNoTrace) {
  const sim::Registry reg = Registry::standard().with(above_entry(), "migration");
  const Outcome r = run(reg, {}, "/tmp/ghostflip_test_pipeline_plain");
  EXPECT_EQ(r.pipeline.find("above"), std::string::npos);
  EXPECT_EQ(r.stats.find("above_count"), std::string::npos);
  EXPECT_EQ(r.xdmf.find("\"above\""), std::string::npos);
  // Its table is an error without the effect.
  EXPECT_THROW(test::scene_from_text(test::box_scene_text("pipe", 16, "[0.25, 0.5, 1.0]"), {"above.height=0.3"}, reg),
               core::InputError);
}
