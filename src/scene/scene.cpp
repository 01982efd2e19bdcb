#include "src/scene/scene.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

namespace ghostflip {
namespace {

std::string describe(const toml::node& n) {
  std::ostringstream s;
  if (n.is_table()) return "a table";
  if (n.is_array()) {
    s << *n.as_array();
    return s.str();
  }
  if (n.is_string()) return "\"" + n.value<std::string>().value() + "\"";
  n.visit([&](auto&& v) { s << v; });
  return s.str();
}

/// Reads keys from the scene table, remembers which were read, and reports
/// every problem as "file: key 'k': expected ..., got ...".
class Reader {
 public:
  Reader(const toml::table& root, std::string file) : root_(root), file_(std::move(file)) {}

  [[noreturn]] void fail(const std::string& key, const std::string& expected, const toml::node* got) const {
    std::string msg = file_ + ": key '" + key + "': expected " + expected;
    if (got) msg += ", got " + describe(*got);
    throw SceneError(msg);
  }
  [[noreturn]] void fail(const std::string& key, const std::string& msg) const {
    throw SceneError(file_ + ": key '" + key + "': " + msg);
  }

  const toml::node* find(const toml::table& t, const std::string& prefix, const std::string& key) {
    const std::string full = prefix.empty() ? key : prefix + "." + key;
    used_.insert(full);
    return t.get(key);
  }

  double number(const toml::table& t, const std::string& prefix, const std::string& key, double def, double lo,
                double hi, bool lo_open = false) {
    const std::string full = prefix.empty() ? key : prefix + "." + key;
    const toml::node* n = find(t, prefix, key);
    if (!n) return def;
    if (!n->is_number()) fail(full, "a number", n);
    const double v = n->value<double>().value();
    if (!std::isfinite(v) || v < lo || v > hi || (lo_open && v == lo)) {
      std::ostringstream r;
      r << "a number in " << (lo_open ? "(" : "[") << lo << ", " << hi << "]";
      fail(full, r.str(), n);
    }
    return v;
  }

  long long integer(const toml::table& t, const std::string& prefix, const std::string& key, long long def,
                    long long lo, long long hi) {
    const std::string full = prefix.empty() ? key : prefix + "." + key;
    const toml::node* n = find(t, prefix, key);
    if (!n) return def;
    if (!n->is_integer()) fail(full, "an integer", n);
    const long long v = n->value<long long>().value();
    if (v < lo || v > hi) fail(full, "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]", n);
    return v;
  }

  bool boolean(const toml::table& t, const std::string& prefix, const std::string& key, bool def) {
    const std::string full = prefix.empty() ? key : prefix + "." + key;
    const toml::node* n = find(t, prefix, key);
    if (!n) return def;
    if (!n->is_boolean()) fail(full, "true or false", n);
    return n->value<bool>().value();
  }

  std::string string(const toml::table& t, const std::string& prefix, const std::string& key, const std::string& def,
                     const std::vector<std::string>& allowed = {}) {
    const std::string full = prefix.empty() ? key : prefix + "." + key;
    const toml::node* n = find(t, prefix, key);
    if (!n) return def;
    std::string expected = "a string";
    if (!allowed.empty()) {
      expected = "one of";
      for (const auto& a : allowed) expected += " \"" + a + "\"";
    }
    if (!n->is_string()) fail(full, expected, n);
    std::string v = n->value<std::string>().value();
    if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), v) == allowed.end()) fail(full, expected, n);
    return v;
  }

  Vec3 vec3(const toml::table& t, const std::string& prefix, const std::string& key, const Vec3* def,
            double lo = -1e300, double hi = 1e300) {
    const std::string full = prefix.empty() ? key : prefix + "." + key;
    const toml::node* n = find(t, prefix, key);
    if (!n) {
      if (!def) fail(full, "is required (an array of 3 numbers)");
      return *def;
    }
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3) fail(full, "an array of 3 numbers", n);
    Vec3 v;
    for (int c = 0; c < 3; ++c) {
      const toml::node& e = *a->get(c);
      if (!e.is_number()) fail(full, "an array of 3 numbers", n);
      v[c] = e.value<double>().value();
      if (!std::isfinite(v[c]) || v[c] < lo || v[c] > hi) {
        std::ostringstream r;
        r << "an array of 3 numbers in [" << lo << ", " << hi << "]";
        fail(full, r.str(), n);
      }
    }
    return v;
  }

  Index3 index3(const toml::table& t, const std::string& prefix, const std::string& key, Index3 def, long long lo,
                long long hi) {
    const std::string full = prefix.empty() ? key : prefix + "." + key;
    const toml::node* n = find(t, prefix, key);
    if (!n) return def;
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3) fail(full, "an array of 3 integers", n);
    Index3 v;
    for (int c = 0; c < 3; ++c) {
      const toml::node& e = *a->get(c);
      if (!e.is_integer()) fail(full, "an array of 3 integers", n);
      long long x = e.value<long long>().value();
      if (x < lo || x > hi)
        fail(full, "an array of 3 integers in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]", n);
      v[c] = static_cast<int>(x);
    }
    return v;
  }

  const toml::table* table(const toml::table& t, const std::string& prefix, const std::string& key) {
    const std::string full = prefix.empty() ? key : prefix + "." + key;
    const toml::node* n = find(t, prefix, key);
    if (!n) return nullptr;
    if (!n->is_table()) fail(full, "a table", n);
    return n->as_table();
  }

  /// The elements of an array of tables ([[fluid.block]]); prefix of element e is key[e].
  std::vector<const toml::table*> tables(const toml::table& t, const std::string& prefix, const std::string& key) {
    const std::string full = prefix.empty() ? key : prefix + "." + key;
    const toml::node* n = find(t, prefix, key);
    std::vector<const toml::table*> out;
    if (!n) return out;
    const toml::array* a = n->as_array();
    if (!a || !a->is_array_of_tables()) fail(full, "an array of tables ([[" + full + "]])", n);
    for (const auto& e : *a) out.push_back(e.as_table());
    return out;
  }

  /// Every key present in the file but never read is an error.
  void check_unknown(const toml::table& t, const std::string& prefix) const {
    for (auto&& [k, v] : t) {
      const std::string full = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
      if (!used_.count(full)) throw SceneError(file_ + ": unknown key '" + full + "' (see ghostflip --help-scene)");
      if (v.is_table()) check_unknown(*v.as_table(), full);
      if (v.is_array_of_tables()) {
        int e = 0;
        for (const auto& el : *v.as_array()) check_unknown(*el.as_table(), full + "[" + std::to_string(e++) + "]");
      }
    }
  }

  const std::string& file() const { return file_; }

 private:
  const toml::table& root_;
  std::string file_;
  std::set<std::string> used_;
};

void apply_override(toml::table& root, const std::string& file, const std::string& arg) {
  const auto eq = arg.find('=');
  if (eq == std::string::npos || eq == 0) throw SceneError("command line: override '" + arg + "': expected key=value");
  const std::string key = arg.substr(0, eq);
  std::string value = arg.substr(eq + 1);
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    // A bare word (out/x, sharp) is taken as a string.
    parsed = toml::table{};
    parsed.insert("v", value);
  }
  toml::table* t = &root;
  std::string rest = key;
  for (;;) {
    const auto dot = rest.find('.');
    if (dot == std::string::npos) break;
    const std::string part = rest.substr(0, dot);
    rest = rest.substr(dot + 1);
    toml::node* n = t->get(part);
    if (!n) {
      t->insert(part, toml::table{});
      n = t->get(part);
    }
    if (!n->is_table()) throw SceneError(file + ": override '" + arg + "': '" + part + "' is not a table in the scene");
    t = n->as_table();
  }
  if (toml::node* existing = t->get(rest); existing && existing->is_table())
    throw SceneError(file + ": override '" + arg + "': key '" + key + "' is a table, not a value");
  t->insert_or_assign(rest, *parsed.get("v"));
}

/// Copies the keys of src into dst; tables present in both are merged.
void merge_tables(toml::table& dst, const toml::table& src) {
  for (auto&& [k, v] : src) {
    toml::node* d = dst.get(k.str());
    if (v.is_table() && d && d->is_table())
      merge_tables(*d->as_table(), *v.as_table());
    else
      dst.insert_or_assign(k.str(), v);
  }
}

}  // namespace

Scene load_scene(const std::string& file, const std::vector<std::string>& overrides) {
  toml::table root;
  {
    std::ifstream probe(file);
    if (!probe) throw SceneError(file + ": cannot open the scene file");
  }
  try {
    root = toml::parse_file(file);
  } catch (const toml::parse_error& e) {
    std::ostringstream s;
    s << file << ":" << e.source().begin.line << ":" << e.source().begin.column
      << ": not valid TOML: " << e.description();
    throw SceneError(s.str());
  }
  // Profiles: profile = "<name>" (in the file or on the command line)
  // applies the keys of the file's [profiles.<name>] table over the scene's;
  // the command-line overrides still win. The tables themselves are dropped.
  {
    toml::table probe;
    if (const toml::node* n = root.get("profile")) probe.insert("profile", *n);
    for (const auto& o : overrides)
      if (o.rfind("profile=", 0) == 0) apply_override(probe, file, o);
    std::string profile;
    if (const toml::node* n = probe.get("profile")) {
      const auto v = n->value<std::string>();
      if (!v) throw SceneError(file + ": key 'profile': expected a profile name (a string)");
      profile = *v;
    }
    const toml::table* all = root.get("profiles") ? root.get("profiles")->as_table() : nullptr;
    if (!profile.empty()) {
      const toml::table* pt = all && all->get(profile) ? all->get(profile)->as_table() : nullptr;
      if (!pt) {
        std::string names;
        if (all)
          for (auto&& [k, v] : *all) names += (names.empty() ? "" : ", ") + std::string(k.str());
        throw SceneError(file + ": key 'profile': no table [profiles." + profile +
                         "] in the scene (profiles: " + (names.empty() ? "none" : names) + ")");
      }
      const toml::table chosen = *pt;
      merge_tables(root, chosen);
    }
    root.erase("profiles");
  }
  for (const auto& o : overrides) apply_override(root, file, o);

  Reader r(root, file);
  Scene s;
  s.file = file;
  s.name = r.string(root, "", "name", "");
  if (s.name.empty()) r.fail("name", "a non-empty string naming the scene", root.get("name"));
  s.profile = r.string(root, "", "profile", "");

  // [domain]
  const toml::table* dom = r.table(root, "", "domain");
  if (!dom) r.fail("domain", "is required (a table with size and cells)");
  const Vec3 size = r.vec3(*dom, "domain", "size", nullptr, 1e-9, 1e9);
  s.grid.cells = r.index3(*dom, "domain", "cells", {0, 0, 0}, 4, 4096);
  if (s.grid.cells[0] == 0) r.fail("domain.cells", "is required (an array of 3 integers >= 4)");
  s.grid.dx = size.x / s.grid.cells[0];
  for (int a = 1; a < 3; ++a)
    if (std::abs(size[a] / s.grid.cells[a] - s.grid.dx) > 1e-9 * s.grid.dx)
      r.fail("domain.cells", "cells per axis giving cubic cells (size[a]/cells[a] equal on every axis)",
             dom->get("cells"));

  // [time]
  if (const toml::table* t = r.table(root, "", "time")) {
    s.end_time = r.number(*t, "time", "end", s.end_time, 0, 1e6, true);
    s.fps = r.number(*t, "time", "fps", s.fps, 0, 1e6, true);
    s.cfl = r.number(*t, "time", "cfl", s.cfl, 0, 2, true);
    s.max_dt = r.number(*t, "time", "max_dt", s.max_dt, 0, 1e3, true);
    s.max_steps = r.integer(*t, "time", "max_steps", 0, 0, 1000000000);
  }
  // [physics]
  if (const toml::table* t = r.table(root, "", "physics")) {
    s.gravity = r.vec3(*t, "physics", "gravity", &s.gravity, -1e4, 1e4);
    s.density = r.number(*t, "physics", "density", s.density, 0, 1e6, true);
  }
  // [flip]
  if (const toml::table* t = r.table(root, "", "flip")) {
    s.flip_ratio = r.number(*t, "flip", "flip_ratio", s.flip_ratio, 0, 1);
    const std::string k = r.string(*t, "flip", "kernel", "trilinear", {"trilinear", "sharp"});
    s.kernel = k == "sharp" ? Kernel::Sharp : Kernel::Trilinear;
    s.sharp_radius = r.number(*t, "flip", "sharp_radius", s.sharp_radius, 0, 4, true);
    s.sharp_clamp = r.number(*t, "flip", "sharp_clamp", s.sharp_clamp, 0, 1, true);
    s.particles_per_axis = static_cast<int>(r.integer(*t, "flip", "particles_per_cell", 2, 1, 4));
    s.jitter = r.number(*t, "flip", "jitter", s.jitter, 0, 0.5);
    s.seed = r.integer(*t, "flip", "seed", s.seed, 0, (1LL << 62));
    s.particle_radius = r.number(*t, "flip", "particle_radius", s.particle_radius, 0, 4);
  }
  // Half the domain's shortest side bounds every length below.
  const Vec3 L = s.grid.size();
  auto inside_domain = [&](const std::string& key, const Vec3& lo, const Vec3& hi, const toml::table& t,
                           const char* lo_key, const char* hi_key) {
    for (int a = 0; a < 3; ++a) {
      if (!(lo[a] < hi[a]))
        r.fail(key + "." + hi_key, std::string("greater than ") + lo_key + " on every axis", t.get(hi_key));
      if (lo[a] < 0 || hi[a] > L[a])
        r.fail(key, "a region inside the domain [0, size]", t.get(lo[a] < 0 ? lo_key : hi_key));
    }
  };
  // [[fluid.block]], [[fluid.sphere]]
  if (const toml::table* f = r.table(root, "", "fluid")) {
    int e = 0;
    for (const toml::table* b : r.tables(*f, "fluid", "block")) {
      const std::string p = "fluid.block[" + std::to_string(e++) + "]";
      const Vec3 zero{};
      FluidBlock fb{r.vec3(*b, p, "min", nullptr), r.vec3(*b, p, "max", nullptr), r.vec3(*b, p, "velocity", &zero)};
      inside_domain(p, fb.lo, fb.hi, *b, "min", "max");
      s.fluid_blocks.push_back(fb);
    }
    e = 0;
    for (const toml::table* b : r.tables(*f, "fluid", "sphere")) {
      const std::string p = "fluid.sphere[" + std::to_string(e++) + "]";
      const Vec3 zero{};
      FluidSphere fs{r.vec3(*b, p, "center", nullptr), r.number(*b, p, "radius", -1, 0, 1e9, true),
                     r.vec3(*b, p, "velocity", &zero)};
      if (fs.radius < 0) r.fail(p + ".radius", "is required (a positive number)");
      const Vec3 rr{fs.radius, fs.radius, fs.radius};
      inside_domain(p, fs.center - rr, fs.center + rr, *b, "center", "radius");
      s.fluid_spheres.push_back(fs);
    }
  }
  if (s.fluid_blocks.empty() && s.fluid_spheres.empty())
    r.fail("fluid", "at least one [[fluid.block]] or [[fluid.sphere]]");
  // [[solid.box]], [[solid.sphere]]
  std::vector<std::pair<std::string, bool>> moving_keys;  // (solid, moves), checked against the effects
  if (const toml::table* f = r.table(root, "", "solid")) {
    int e = 0;
    for (const toml::table* b : r.tables(*f, "solid", "box")) {
      const std::string p = "solid.box[" + std::to_string(e++) + "]";
      SolidBox sb;
      sb.lo = r.vec3(*b, p, "min", nullptr);
      sb.hi = r.vec3(*b, p, "max", nullptr);
      for (int a = 0; a < 3; ++a)
        if (!(sb.lo[a] < sb.hi[a])) r.fail(p + ".max", "greater than min on every axis", b->get("max"));
      const Vec3 zero{}, centre = 0.5 * (sb.lo + sb.hi);
      sb.velocity = r.vec3(*b, p, "velocity", &zero, -1e3, 1e3);
      sb.angular_velocity = r.vec3(*b, p, "angular_velocity", &zero, -1e4, 1e4);
      sb.pivot = r.vec3(*b, p, "pivot", &centre);
      const Vec3 y{0, 1, 0};
      sb.axis = r.vec3(*b, p, "axis", &y, -1e3, 1e3);
      if (norm(sb.axis) <= 0) r.fail(p + ".axis", "a non-zero vector", b->get("axis"));
      sb.axis = (1.0 / norm(sb.axis)) * sb.axis;
      int kf = 0;
      for (const toml::table* k : r.tables(*b, p, "keyframes")) {
        const std::string q = p + ".keyframes[" + std::to_string(kf++) + "]";
        SolidKeyframe key;
        key.time = r.number(*k, q, "time", -1, 0, 1e6, false);
        if (key.time < 0) r.fail(q + ".time", "is required (a time >= 0, s)");
        key.offset = r.vec3(*k, q, "offset", &zero, -1e3, 1e3);
        key.angle = r.number(*k, q, "angle", 0.0, -1e6, 1e6, false) * M_PI / 180;  // degrees in the file
        key.axis = r.vec3(*k, q, "axis", &sb.axis, -1e3, 1e3);
        if (norm(key.axis) <= 0) r.fail(q + ".axis", "a non-zero vector", k->get("axis"));
        key.axis = (1.0 / norm(key.axis)) * key.axis;
        if (!sb.keyframes.empty() && !(key.time > sb.keyframes.back().time))
          r.fail(q + ".time", "later than the keyframe before", k->get("time"));
        sb.keyframes.push_back(key);
      }
      if (!sb.keyframes.empty() && (norm(sb.velocity) > 0 || norm(sb.angular_velocity) > 0))
        r.fail(p + ".keyframes", "either keyframes or velocity/angular_velocity, not both");
      moving_keys.push_back({p, norm(sb.velocity) > 0 || norm(sb.angular_velocity) > 0 || sb.keyframes.size() > 1});
      s.solid_boxes.push_back(sb);
    }
    e = 0;
    for (const toml::table* b : r.tables(*f, "solid", "sphere")) {
      const std::string p = "solid.sphere[" + std::to_string(e++) + "]";
      const Vec3 zero{};
      SolidSphere ss{r.vec3(*b, p, "center", nullptr), r.number(*b, p, "radius", -1, 0, 1e9, true),
                     r.vec3(*b, p, "velocity", &zero, -1e3, 1e3)};
      if (ss.radius < 0) r.fail(p + ".radius", "is required (a positive number)");
      moving_keys.push_back({p, norm(ss.velocity) > 0});
      s.solid_spheres.push_back(ss);
    }
  }
  // effects = [...] and [sheets]
  if (const toml::node* e = r.find(root, "", "effects")) {
    const toml::array* a = e->as_array();
    if (!a) r.fail("effects", "an array of effect names (\"thin_sheets\", \"ghost_mass\")", e);
    for (const auto& el : *a) {
      const auto v = el.value<std::string>();
      if (!v || (*v != "thin_sheets" && *v != "ghost_mass" && *v != "moving_solids" && *v != "surface"))
        r.fail("effects", "effect names among \"thin_sheets\", \"ghost_mass\", \"moving_solids\", \"surface\"", &el);
      s.effects.push_back(*v);
    }
  }
  auto has = [&](const char* name) { return std::find(s.effects.begin(), s.effects.end(), name) != s.effects.end(); };
  s.thin_sheets = has("thin_sheets");
  s.ghost_mass = has("ghost_mass");
  s.moving_solids = has("moving_solids");
  s.surface = has("surface");
  bool any_moving = false;
  for (const auto& [key, moves] : moving_keys) {
    if (moves && !s.moving_solids)
      r.fail(key, "moves (velocity or angular_velocity), which needs effect \"moving_solids\" in effects");
    any_moving = any_moving || moves;
  }
  if (s.moving_solids && !any_moving)
    r.fail("effects",
           "effect \"moving_solids\" with no solid that moves (give a solid a velocity or "
           "angular_velocity)");
  if (s.ghost_mass && !s.thin_sheets)
    r.fail("effects",
           "effect \"ghost_mass\" needs effect \"thin_sheets\" (it redistributes the mass of the "
           "particles the sheet stage inserts)");
  if (const toml::table* t = r.table(root, "", "sheets")) {
    if (!s.thin_sheets) r.fail("sheets", "only with effects = [\"thin_sheets\", ...]");
    SheetParams& q = s.sheets;
    q.alpha1 = r.number(*t, "sheets", "alpha1", q.alpha1, 0, 10, true);
    q.alpha2 = r.number(*t, "sheets", "alpha2", q.alpha2, 0, 1, true);
    q.alpha4 = r.number(*t, "sheets", "alpha4", q.alpha4, 0, q.alpha1, true);
    q.alpha3 = r.number(*t, "sheets", "alpha3", q.alpha3, 0, q.alpha4, true);
    q.alpha6 = r.number(*t, "sheets", "alpha6", q.alpha6, 0, 100, true);
    q.alpha7 = r.number(*t, "sheets", "alpha7", q.alpha7, 0, q.alpha3, true);
    q.removal_both = r.string(*t, "sheets", "removal", "either", {"either", "both"}) == "both";
    q.max_particles = r.integer(*t, "sheets", "max_particles", 0, 0, (1LL << 40));
  }
  // Anisotropic surface kernels reuse the sheet stage's covariance: by
  // default whenever that stage runs.
  s.surface_params.anisotropic = s.thin_sheets;
  if (const toml::table* t = r.table(root, "", "surface")) {
    if (!s.surface) r.fail("surface", "only with effects = [\"surface\", ...]");
    SurfaceParams& q = s.surface_params;
    q.factor = static_cast<int>(r.integer(*t, "surface", "factor", q.factor, 1, 8));
    q.kernel_radius = r.number(*t, "surface", "kernel_radius", q.kernel_radius, 0.5, 8, true);
    q.radius = r.number(*t, "surface", "radius", q.radius, 0, q.kernel_radius, false);
    q.anisotropic = r.boolean(*t, "surface", "anisotropic", q.anisotropic);
    q.max_stretch = r.number(*t, "surface", "max_stretch", q.max_stretch, 1, 100, false);
    q.write_level_set = r.boolean(*t, "surface", "write_level_set", q.write_level_set);
    if (q.anisotropic && !s.thin_sheets)
      r.fail("surface.anisotropic",
             "false, or effect \"thin_sheets\" in effects (effect \"surface\" with "
             "anisotropic kernels reuses the covariance of the sheet stage)",
             t->get("anisotropic"));
  }
  // [output]
  s.output_folder = "out/" + s.name;
  if (const toml::table* t = r.table(root, "", "output")) {
    s.output_folder = r.string(*t, "output", "folder", s.output_folder);
    if (s.output_folder.empty()) r.fail("output.folder", "a non-empty path", t->get("folder"));
    s.write_frames = r.boolean(*t, "output", "frames", s.write_frames);
    const toml::node* g = r.find(*t, "output", "grid");
    if (g) {
      const toml::array* a = g->as_array();
      if (!a) r.fail("output.grid", "an array of field names (\"pressure\", \"divergence\", \"liquid\")", g);
      for (const auto& e : *a) {
        const auto v = e.value<std::string>();
        if (v == "pressure")
          s.grid_pressure = true;
        else if (v == "divergence")
          s.grid_divergence = true;
        else if (v == "liquid")
          s.grid_liquid = true;
        else
          r.fail("output.grid", "field names among \"pressure\", \"divergence\", \"liquid\"", &e);
      }
    }
  }
  r.check_unknown(root, "");
  std::ostringstream text;
  text << root;
  s.resolved = text.str();
  return s;
}

std::string scene_keys_help() {
  return R"(Scene keys (TOML; any key can be overridden on the command line as key=value):
  name                   scene name (required); default output folder is out/<name>
  [domain]  size         domain extent [x, y, z] in m (required)
            cells        cells per axis [nx, ny, nz] (required, cubic cells)
  [time]    end          simulated end time in s (default 1)
            fps          frames per second written (default 30)
            cfl          CFL number of the adaptive substeps, (0, 2] (default 1)
            max_dt       largest substep in s (default 0.006, the paper's time step)
            max_steps    stop after this many substeps, 0 = no limit (default 0)
  [physics] gravity      [gx, gy, gz] in m/s^2 (default [0, -9.81, 0])
            density      liquid density in kg/m^3 (default 1000)
  [flip]    flip_ratio   FLIP/PIC blend in [0, 1] (default 0.95)
            kernel       P2G kernel: "trilinear" or "sharp" (paper Eq. 12) (default trilinear)
            sharp_radius alpha5, W_sharp radius in units of d0 (default 1.0)
            sharp_clamp  W_sharp is evaluated at |r| >= sharp_clamp*h (default 0.1)
            particles_per_cell  particles per cell and axis, 1..4 (default 2)
            jitter       seed jitter as a fraction of d0, [0, 0.5] (default 0.1)
            seed         seed of the jitter (default 1)
            particle_radius  r of the free-surface distance in units of d0, [0, 4] (default 1.0)
  [[fluid.block]]  min, max, velocity   a box of liquid
  [[fluid.sphere]] center, radius, velocity   a ball of liquid
  [[solid.box]]    min, max, velocity, angular_velocity (rad/s), pivot (default the centre),
                   or keyframes = [{time, offset, angle (degrees), axis}, ...]; a keyframe's axis
                   defaults to the box's axis (default [0,1,0]); between keyframes of different
                   axes the orientation turns the shortest way at a constant rate
                   a solid box; it moves only with effect "moving_solids"
  [[solid.sphere]] center, radius, velocity   a solid sphere; moves only with "moving_solids"
  effects                stages to run: "thin_sheets", "ghost_mass" (needs thin_sheets), "moving_solids",
                         "surface" (default none)
  profile                name of a [profiles.<name>] table whose keys replace the scene's (default none);
                         e.g. profile=paper on the command line for the paper's Table 2 sizes
  [sheets]  alpha1       W_smooth radius of covariance and density, units of d0 (default 4.0)
            alpha2       thin when sigma3 <= alpha2 sigma1 (default 0.2)
            alpha3       minimum pair distance / empty radius of a candidate, units of d0 (default 0.8)
            alpha4       maximum pair distance, units of d0, <= alpha1 (default 3.5)
            alpha6       removal density threshold, times rho0 (default 0.2)
            alpha7       removal distance, units of d0, < alpha3 (default 0.2)
            removal      "either" (Eq. 13 or Eq. 14) or "both" (default either)
            max_particles  particle budget, 0 = none (default 0)
  [surface] factor       surface cells per FLIP cell and axis, 1..8 (default 2)
            kernel_radius  R of the Zhu-Bridson averaging kernel, units of d0, (0.5, 8] (default 2.0)
            radius       particle radius r, units of d0; 0 = calibrated so that a flat block of seeded
                         particles has its surface on its face (default 0)
            anisotropic  kernels shaped by the sheet stage's covariance, needs "thin_sheets"
                         (default: true when "thin_sheets" runs)
            max_stretch  k_r, the largest eigenvalue ratio an anisotropic kernel follows (default 4)
            write_level_set  the surface-grid level set into the HDF5 frames (default false)
  [output]  folder       output folder (default out/<name>)
            frames       write HDF5 + XDMF frames (default true)
            grid         grid fields per frame: any of "pressure", "divergence", "liquid"
)";
}

}  // namespace ghostflip
