#include "src/scene/scene.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>

namespace ghostflip::scene {

namespace {

/// Velocity components a scene may give (m/s): as for the solids; a liquid
/// of 1e300 m/s ran to NaN.
const config::Range kSpeed{-1e3, 1e3};

void read_domain(const config::Table& root, Scene& s) {
  const auto dom = root.table("domain", "the box [0, size] and its grid (required)");
  if (!dom) root.error("domain", "is required (a table with size and cells)");
  const Vec3 size = dom->vec3("size", std::nullopt, "domain extent [x, y, z] (m)", {1e-9, 1e9});
  s.grid.cells = dom->index3("cells", std::nullopt, 4, 4096, "cells per axis [nx, ny, nz] (cubic cells)");
  s.grid.dx = s.grid.cells[0] > 0 ? size.x / s.grid.cells[0] : 0;
  for (int a = 1; a < 3; ++a)
    dom->require(std::abs(size[a] / s.grid.cells[a] - s.grid.dx) <= 1e-9 * s.grid.dx, "cells",
                 "cells per axis giving cubic cells (size[a]/cells[a] equal on every axis)");
}

void read_time_and_physics(const config::Table& root, Scene& s) {
  if (const auto t = root.table("time", "time stepping")) {
    TimeParams& q = s.time;
    q.end = t->number("end", q.end, config::positive(1e6), "simulated end time (s)");
    q.fps = t->number("fps", q.fps, config::positive(1e6), "frames per second written");
    q.cfl = t->number("cfl", q.cfl, config::positive(5),
                      "CFL number: cells a particle moves per RK2 step, and the fastest per substep (the ghost "
                      "cells grow with it)");
    q.substep_cfl = t->number("substep_cfl", q.cfl, config::positive(10),
                              "cells the fastest particle may move in a substep, cfl to 2 cfl (default cfl): above "
                              "cfl, a particle faster than cfl cells per substep sub-cycles its own path in 2, 4, "
                              "... RK2 steps, so a few fast ones do not set everyone's substep");
    t->require(q.substep_cfl >= q.cfl && q.substep_cfl <= 2 * q.cfl, "substep_cfl",
               "from cfl to 2 cfl (" + std::to_string(q.cfl) + " to " + std::to_string(2 * q.cfl) +
                   "; the ghost cells hold 2 cfl)");
    q.max_dt = t->number("max_dt", q.max_dt, config::positive(1e3), "largest substep (s; the paper's time step)");
    q.max_steps = t->integer("max_steps", 0, 0, 1000000000, "stop after this many substeps, 0 = no limit");
    q.leapfrog = t->string("scheme", "leapfrog",
                           "\"leapfrog\": velocities half a substep behind the positions, kicks over the mean of "
                           "adjacent substeps (second order); \"symplectic_euler\": a kick of the whole substep "
                           "(first order, ahead by a t dt / 2)",
                           {"leapfrog", "symplectic_euler"}) == "leapfrog";
    // Frame numbers are written with 5 digits and counted in an int:
    // end * fps = 3e9 wrapped round and the run stopped after one frame.
    t->require(std::ceil(q.end * q.fps - 1e-9) <= kMaxFrames, "end",
               "at most " + std::to_string(kMaxFrames) + " frames (end * fps = " + std::to_string(q.end * q.fps) + ")");
  }
  if (const auto t = root.table("physics", "physical constants")) {
    s.constants.gravity = t->vec3("gravity", s.constants.gravity, "[gx, gy, gz] (m/s^2)", {-1e4, 1e4});
    s.constants.density = t->number("density", s.constants.density, config::positive(1e6), "liquid density (kg/m^3)");
    s.separating_walls = t->boolean("separating_walls", s.separating_walls,
                                    "the liquid leaves the container walls where they would pull it (they push "
                                    "only); false: every wall holds u . n = 0");
    s.separation_head =
        t->number("separation_head", s.separation_head, {0, 0.5},
                  "cells: a wall holds its liquid while it pushes it with more than this hydrostatic head (at most "
                  "half a cell, a liquid cell centre's head under its surface, so that a pool's walls hold)");
  }
}

void read_fluid(const config::Table& root, Scene& s) {
  // Every region lies inside the domain.
  const Vec3 L = s.grid.size();
  auto inside = [&](const config::Table& t, const Vec3& lo, const Vec3& hi, const char* lo_key, const char* hi_key) {
    if (t.describing()) return;
    for (int a = 0; a < 3; ++a) {
      if (!(lo[a] < hi[a])) t.fail(hi_key, std::string("greater than ") + lo_key + " on every axis");
      if (lo[a] < 0 || hi[a] > L[a])
        t.error("", "expected a region inside the domain [0, size] (" + std::string(lo[a] < 0 ? lo_key : hi_key) +
                        " on axis " + std::to_string(a) + ")");
    }
  };
  const auto f = root.table("fluid", "the liquid at t = 0 (at least one block or sphere)");
  const Vec3 zero{};
  if (f) {
    for (const config::Table& b : f->tables("block", "a box of liquid")) {
      FluidBlock fb{b.vec3("min", std::nullopt, "lower corner (m)"), b.vec3("max", std::nullopt, "upper corner (m)"),
                    b.vec3("velocity", zero, "initial velocity (m/s)", kSpeed)};
      inside(b, fb.lo, fb.hi, "min", "max");
      s.fluid.blocks.push_back(fb);
    }
    for (const config::Table& b : f->tables("sphere", "a ball of liquid")) {
      FluidSphere fs{b.vec3("center", std::nullopt, "centre (m)"),
                     b.number("radius", std::nullopt, config::positive(1e9), "radius (m)"),
                     b.vec3("velocity", zero, "initial velocity (m/s)", kSpeed)};
      const Vec3 r{fs.radius, fs.radius, fs.radius};
      inside(b, fs.center - r, fs.center + r, "center", "radius");
      s.fluid.spheres.push_back(fs);
    }
  }
  root.require(!s.fluid.blocks.empty() || !s.fluid.spheres.empty(), "fluid",
               "at least one [[fluid.block]] or [[fluid.sphere]]");
}

void read_output(const config::Table& root, Scene& s) {
  s.output.folder = "out/" + s.name;
  const auto t = root.table("output", "what a run writes");
  if (!t) return;
  s.output.folder = t->string("folder", s.output.folder, "output folder (default out/<name>)");
  t->require(!s.output.folder.empty(), "folder", "a non-empty path");
  s.output.frames = t->boolean("frames", s.output.frames, "write HDF5 + XDMF frames");
  s.output.vdb = t->boolean("vdb", s.output.vdb,
                            "also write frame_NNNNN.vdb per frame: the particles as an OpenVDB points grid and, with "
                            "the surface effect, its level set (Houdini, Blender)");
  t->require(!s.output.vdb || s.output.frames, "vdb", "false when frames = false (it is written with the frames)");
#ifndef GHOSTFLIP_OPENVDB
  // Asked for, never linked in otherwise (the library and its TBB cost
  // every run start-up time and memory).
  t->require(!s.output.vdb, "vdb",
             "false: this ghostflip was built without OpenVDB (scripts/run builds one with it when the scene or an "
             "override sets output.vdb; or configure with -DGHOSTFLIP_OPENVDB=ON and install libopenvdb-dev)");
#endif
  for (const std::string& g : t->strings("grid", "grid fields per frame", {"pressure", "divergence", "liquid"})) {
    s.output.pressure = s.output.pressure || g == "pressure";
    s.output.divergence = s.output.divergence || g == "divergence";
    s.output.liquid = s.output.liquid || g == "liquid";
  }
  s.output.checkpoint_every =
      t->integer("checkpoint_every", s.output.checkpoint_every, 0, kMaxFrames,
                 "write a checkpoint (checkpoint_<substeps>.h5, for ghostflip --restart) every this many frames; "
                 "0: only when stopped by SIGTERM, SIGINT or SIGUSR1");
  s.output.checkpoint_keep =
      t->integer("checkpoint_keep", s.output.checkpoint_keep, 1, 1000, "newest checkpoints kept (older ones removed)");
}

/// effects = [...], the dependencies between effects and the solids that
/// move, then each named effect's table.
void read_effects(const config::Table& root, Scene& s, const std::vector<StageSpec>& specs) {
  std::vector<std::string> names;
  std::string listed;
  std::string doc = "stages to run, any of:";
  for (const auto& e : specs) {
    if (!e.effect) continue;
    names.push_back(e.name);
    listed += (listed.empty() ? "\"" : ", \"") + e.name + "\"";
    doc += "\n      " + e.name + ": " + e.summary;
  }
  s.effects = root.strings("effects", doc.c_str(), names, "effect names among " + listed);
  for (const auto& e : specs) {
    if (!e.effect || !s.has(e.name)) continue;
    for (const auto& need : e.needs)
      if (!s.has(need)) root.error("effects", "effect \"" + e.name + "\" needs effect \"" + need + "\"");
  }
  if (!s.has("moving_solids") && !s.solids.moving.empty())
    root.error(s.solids.moving.front(),
               "moves (velocity, angular_velocity or keyframes), which needs effect \"moving_solids\" in effects");
  const ParseContext ctx{root, s.effects, s.solids};
  for (const auto& e : specs) {
    const bool runs = s.runs(e);
    std::optional<config::Table> t;
    if (!e.table.empty()) {
      if (!root.describing() && root.has(e.table.c_str()) && !runs)
        root.error(e.table, "only with effects = [\"" + e.name + "\", ...]");
      const std::string what = e.effect ? "parameters of effect \"" + e.name + "\"" : e.summary;
      t = root.table(e.table.c_str(), what.c_str());
    }
    if (e.parse && (runs || root.describing())) s.stage_params[e.name] = e.parse(t ? &*t : nullptr, ctx);
  }
}

void read_scene(config::Document& doc, Scene& s, const std::vector<StageSpec>& specs) {
  const config::Table root = doc.root();
  s.name = root.string("name", "", "scene name (required; the default output folder is out/<name>)");
  root.require(!s.name.empty(), "name", "a non-empty string naming the scene");
  // The name becomes file names (<name>.xmf, the default folder) and XML
  // attributes: a '/' made a path the run could not write after frame 0.
  const bool portable = !s.name.empty() && s.name[0] != '.' && s.name.size() <= 100 &&
                        std::all_of(s.name.begin(), s.name.end(), [](char c) {
                          return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
                        });
  root.require(
      portable, "name",
      "a portable file name: letters, digits, '_', '-' and '.', not starting with '.', at most 100 characters");
  root.string("profile", "",
              "a [profiles.<name>] table whose keys replace the scene's (profile=paper: Table 2's sizes)");
  s.profile = doc.profile();
  read_domain(root, s);
  read_time_and_physics(root, s);
  s.flip = flip::parse_flip(root);
  s.constants.grid = s.grid;
  s.constants.d0 = s.grid.dx / s.flip.particles_per_axis;
  read_fluid(root, s);
  s.solids = solids::parse_solids(root);
  read_effects(root, s, specs);
  read_output(root, s);
}

}  // namespace

bool ParseContext::has(const std::string& effect) const {
  return std::find(effects.begin(), effects.end(), effect) != effects.end();
}

bool Scene::has(const std::string& effect) const {
  return std::find(effects.begin(), effects.end(), effect) != effects.end();
}

const std::vector<std::pair<std::string, std::string>>& presets() {
  // Chosen from the accuracy study (scripts/study; docs/accuracy.md has
  // each one's measured error and cost). Resolution is left to the scene.
  // draft: twice the step; Martin & Moyce's front and the sloshing period
  // unchanged, the residual column height 1.4x the error, half the time.
  // production: the defaults. reference: half the step and FLIP 0.99,
  // which cut the sloshing's numerical decay per period from 2% to 0.4%.
  static const std::vector<std::pair<std::string, std::string>> p = {
      {"draft", "[time]\ncfl = 2.0\nmax_dt = 0.012\n"},
      {"production", "[time]\ncfl = 1.0\nmax_dt = 0.006\n[flip]\nflip_ratio = 0.95\n"},
      {"reference", "[time]\ncfl = 0.5\nmax_dt = 0.003\n[flip]\nflip_ratio = 0.99\n"},
  };
  return p;
}

Scene load(const std::string& file, const std::vector<std::string>& overrides, const std::vector<StageSpec>& effects) {
  return load_text(file, config::read_scene_text(file), overrides, effects);
}

Scene load_text(const std::string& file, const std::string& text, const std::vector<std::string>& overrides,
                const std::vector<StageSpec>& effects) {
  config::Document doc(file, text, overrides, presets());
  Scene s;
  s.file = file;
  s.text = text;
  s.overrides = overrides;
  read_scene(doc, s, effects);
  doc.check_unknown();
  s.resolved = doc.resolved();
  // Every other profile is read too: a key misspelt in a profile the run
  // does not select passed silently until someone selected it.
  for (const std::string& name : doc.profiles()) {
    if (name == doc.profile()) continue;
    try {
      config::Document other(file, text, {"profile=" + name}, presets());
      Scene unused;
      unused.file = file;
      read_scene(other, unused, effects);
      other.check_unknown();
    } catch (const core::InputError& e) {
      throw core::InputError("profile '" + name + "' (every profile is checked at load): " + e.what());
    }
  }
  return s;
}

std::string keys_help(const std::vector<StageSpec>& effects) {
  config::Document doc;
  Scene s;
  read_scene(doc, s, effects);
  std::string out =
      "Scene keys (TOML; any key can be overridden on the command line as key=value, e.g. time.end=0.5):\n";
  for (const auto& line : doc.help_lines()) out += line + "\n";
  return out;
}

}  // namespace ghostflip::scene
