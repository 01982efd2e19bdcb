#include "src/io/view_state.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "src/io/files.hpp"

namespace ghostflip::io {

namespace {

// Proxy ids of the state; ParaView maps them to its own when it loads it.
enum Id : int {
  kTimeKeeper = 1,
  kAnimation = 2,
  kTimeCue = 3,
  kParticles = 10,
  kSpeed = 11,
  kSurface = 12,
  kGrid = 13,
  kDomain = 14,
  kView = 20,
  kLayout = 21,
  kSpeedLut = 30,
  kSpeedOpacity = 31,
  kSpeedBar = 32,
  kGridLut = 40,
  kGridOpacity = 41,
  kParticlesShown = 50,
  kSurfaceShown = 51,
  kGridShown = 52,
  kDomainShown = 53,
};

// Colour map "Jet" (ParaView's preset, on [0, 1]): the colours
// scripts/render_scene has used, slow water blue and fast water red.
const double kJet[][4] = {{0, 0, 0, 0.5625},   {0.111111, 0, 0, 1}, {0.365079, 0, 1, 1}, {0.492063, 0.5, 1, 0.5},
                          {0.619048, 1, 1, 0}, {0.873016, 1, 0, 0}, {1, 0.5, 0, 0}};

/// Writes the XML of a state's proxies: the only place that knows how
/// ParaView spells a property.
class State {
 public:
  State() { x_.precision(17); }
  void begin(const char* group, const char* type, int id, int servers) {
    id_ = id;
    x_ << "    <Proxy group=\"" << group << "\" type=\"" << type << "\" id=\"" << id << "\" servers=\"" << servers
       << "\">\n";
  }
  void end() { x_ << "    </Proxy>\n"; }
  /// A property of plain values (numbers as text, or strings).
  void values(const char* name, const std::vector<std::string>& v) {
    open(name, v.size());
    for (size_t i = 0; i < v.size(); ++i)
      x_ << "        <Element index=\"" << i << "\" value=\"" << xml_escape(v[i]) << "\"/>\n";
    x_ << "      </Property>\n";
  }
  void text(const char* name, const std::string& v) { values(name, {v}); }
  void number(const char* name, double v) { numbers(name, {v}); }
  void numbers(const char* name, const std::vector<double>& v) {
    std::vector<std::string> s;
    for (const double d : v) s.push_back(str(d));
    values(name, s);
  }
  /// A property naming other proxies of the state (an input: its output port 0).
  void proxies(const char* name, const std::vector<int>& ids, bool input = false) {
    open(name, ids.size());
    for (const int i : ids)
      x_ << "        <Proxy value=\"" << i << "\"" << (input ? " output_port=\"0\"" : "") << "/>\n";
    x_ << "      </Property>\n";
  }
  /// Colouring by a point (association 0) or cell (1) array; empty: solid colour.
  void colour_by(int association, const std::string& array) {
    values("ColorArrayName", {"", "", "", std::to_string(association), array});
  }
  void raw(const std::string& s) { x_ << s; }
  std::string str(double d) const {
    std::ostringstream o;
    o.precision(17);
    o << d;
    return o.str();
  }
  std::string done() const { return x_.str(); }

 private:
  void open(const char* name, size_t n) {
    x_ << "      <Property name=\"" << name << "\" id=\"" << id_ << "." << name << "\" number_of_elements=\"" << n
       << "\">\n";
  }
  std::ostringstream x_;
  int id_ = 0;
};

/// A colour map and its opacity function (ParaView pairs them by name).
void colour_map(State& st, int lut, int opacity, double lo, double hi) {
  st.begin("piecewise_functions", "PiecewiseFunction", opacity, 21);
  st.numbers("Points", {lo, 0, 0.5, 0, hi, 1, 0.5, 0});
  st.end();
  st.begin("lookup_tables", "PVLookupTable", lut, 21);
  std::vector<double> points;
  for (const auto& p : kJet) points.insert(points.end(), {lo + p[0] * (hi - lo), p[1], p[2], p[3]});
  st.numbers("RGBPoints", points);
  st.number("ColorSpace", 0);  // RGB, as the preset interpolates
  // The range above is what the view opens with: ParaView rescales when
  // the time changes, not when it loads a state.
  st.number("ScalarRangeInitialized", 1);
  // Grow with every time step shown: a played series keeps one scale, wide
  // enough for the fastest frame it has shown.
  st.number("AutomaticRescaleRangeMode", 1);
  st.proxies("ScalarOpacityFunction", {opacity});
  st.end();
}

/// A representation of `input` in the view.
void shown(State& st, const char* type, int id, int input, const char* representation, bool visible) {
  st.begin("representations", type, id, 21);
  st.proxies("Input", {input}, true);
  st.text("Representation", representation);
  st.number("Visibility", visible ? 1 : 0);
}

}  // namespace

std::string view_state_name(const std::string& scene_name) {
  return scene_name + ".pvsm";
}

ViewSources view_sources(const scene::Scene& scene, bool surface) {
  const std::string folder = std::filesystem::absolute(scene.output.folder).lexically_normal().string() + "/";
  ViewSources s;
  s.particles = folder + scene.name + ".xmf";
  if (surface) s.surface = folder + "surface.pvd";
  const scene::OutputParams& o = scene.output;
  if (o.pressure || o.divergence || o.liquid) {
    s.grid = folder + scene.name + "_grid.xmf";
    s.grid_field = o.pressure ? "pressure" : (o.divergence ? "divergence" : "liquid");
  }
  s.hi = scene.grid.size();
  s.time = scene.time.end;
  double v0 = 0;
  for (const scene::FluidBlock& b : scene.fluid.blocks) v0 = std::max(v0, core::norm(b.velocity));
  for (const scene::FluidSphere& b : scene.fluid.spheres) v0 = std::max(v0, core::norm(b.velocity));
  const double g = core::norm(scene.constants.gravity);
  const double height = g > 0 ? std::abs(core::dot(s.hi, scene.constants.gravity)) / g : 0;
  s.speed_top = std::sqrt(v0 * v0 + 2 * g * height);
  if (!(s.speed_top > 0)) s.speed_top = 1;  // no gravity, water at rest: any scale
  if (s.grid_field == "pressure" && g * height > 0) s.grid_top = scene.constants.density * g * height;
  return s;
}

std::string view_state(const ViewSources& s) {
  const bool surface = !s.surface.empty(), grid = !s.grid.empty();
  constexpr double kPi = 3.14159265358979323846;
  State st;
  st.raw("<GenericParaViewApplication>\n  <ServerManagerState version=\"5.11.0\">\n");

  // The time series: the keeper follows the readers' times; the scene
  // snaps to them (play mode 2), one animation frame per written frame.
  std::vector<int> readers{kParticles};
  if (surface) readers.push_back(kSurface);
  if (grid) readers.push_back(kGrid);
  st.begin("misc", "TimeKeeper", kTimeKeeper, 16);
  st.proxies("TimeSources", readers);
  st.proxies("Views", {kView});
  st.number("Time", s.time);
  st.end();
  st.begin("animation", "TimeAnimationCue", kTimeCue, 16);
  st.proxies("AnimatedProxy", {kTimeKeeper});
  st.text("AnimatedPropertyName", "Time");
  st.number("UseAnimationTime", 1);
  st.end();
  st.begin("animation", "AnimationScene", kAnimation, 16);
  st.proxies("Cues", {kTimeCue});
  st.proxies("TimeKeeper", {kTimeKeeper});
  st.proxies("ViewModules", {kView});
  st.number("PlayMode", 2);
  st.number("AnimationTime", s.time);
  st.end();

  // The sources.
  st.begin("sources", "XdmfReader", kParticles, 1);
  st.values("FileNames", {s.particles});
  st.end();
  st.begin("filters", "Calculator", kSpeed, 1);
  st.proxies("Input", {kParticles}, true);
  st.number("AttributeType", 0);  // point data
  st.text("Function", "mag(velocity)");
  st.text("ResultArrayName", "speed");
  st.end();
  if (surface) {
    st.begin("sources", "PVDReader", kSurface, 1);
    st.text("FileName", s.surface);
    st.end();
  }
  if (grid) {
    st.begin("sources", "XdmfReader", kGrid, 1);
    st.values("FileNames", {s.grid});
    st.end();
  }
  const core::Vec3 size{s.hi.x - s.lo.x, s.hi.y - s.lo.y, s.hi.z - s.lo.z};
  const core::Vec3 centre{(s.lo.x + s.hi.x) / 2, (s.lo.y + s.hi.y) / 2, (s.lo.z + s.hi.z) / 2};
  st.begin("sources", "CubeSource", kDomain, 1);
  st.numbers("Center", {centre.x, centre.y, centre.z});
  st.number("XLength", size.x);
  st.number("YLength", size.y);
  st.number("ZLength", size.z);
  st.end();

  // Colour maps: the particles' speed, and the grid field's.
  colour_map(st, kSpeedLut, kSpeedOpacity, 0, s.speed_top);
  if (grid) colour_map(st, kGridLut, kGridOpacity, 0, s.grid_top);

  // What the view shows, and how.
  std::vector<int> in_view{kParticlesShown, kDomainShown, kSpeedBar};
  shown(st, "UnstructuredGridRepresentation", kParticlesShown, kSpeed, "Points", true);
  st.colour_by(0, "speed");
  st.proxies("LookupTable", {kSpeedLut});
  st.proxies("ScalarOpacityFunction", {kSpeedOpacity});
  st.number("PointSize", 3);
  st.end();
  if (surface) {
    // Translucent, so that the particles inside stay visible through it.
    in_view.push_back(kSurfaceShown);
    shown(st, "GeometryRepresentation", kSurfaceShown, kSurface, "Surface", true);
    st.colour_by(0, "");
    st.numbers("DiffuseColor", {0.75, 0.85, 1.0});
    st.numbers("AmbientColor", {0.75, 0.85, 1.0});
    st.number("Opacity", 0.3);
    st.number("Specular", 0.4);
    st.end();
  }
  if (grid) {
    // A slice through the middle, hidden: shown, it would hide half the water.
    in_view.push_back(kGridShown);
    shown(st, "UniformGridRepresentation", kGridShown, kGrid, "Slice", false);
    st.colour_by(1, s.grid_field);
    st.proxies("LookupTable", {kGridLut});
    st.proxies("ScalarOpacityFunction", {kGridOpacity});
    st.end();
  }
  shown(st, "GeometryRepresentation", kDomainShown, kDomain, "Outline", true);
  st.colour_by(0, "");
  st.numbers("DiffuseColor", {0.85, 0.85, 0.85});
  st.numbers("AmbientColor", {0.85, 0.85, 0.85});
  st.end();
  st.begin("representations", "ScalarBarWidgetRepresentation", kSpeedBar, 21);
  st.proxies("LookupTable", {kSpeedLut});
  st.text("Title", "speed (m/s)");
  st.text("ComponentTitle", "");
  st.text("RangeLabelFormat", "%-#.3g");  // the ends as the ticks are (ParaView's default: 3.2e+00)
  st.number("Visibility", 1);
  st.number("Enabled", 1);
  st.end();

  // The camera: at the domain's centre from above a corner (35 degrees
  // round the vertical, 25 up), near enough that the box fills the view
  // (its bounding sphere fits the 30 degree view angle with room to spare).
  const double radius = 0.5 * std::sqrt(size.x * size.x + size.y * size.y + size.z * size.z);
  const double az = 35 * kPi / 180, el = 25 * kPi / 180, distance = radius / std::sin(15 * kPi / 180) / 1.3;
  const core::Vec3 eye{centre.x + distance * std::sin(az) * std::cos(el), centre.y + distance * std::sin(el),
                       centre.z + distance * std::cos(az) * std::cos(el)};
  st.begin("views", "RenderView", kView, 21);
  st.proxies("Representations", in_view);
  st.numbers("ViewSize", {1280, 720});
  st.number("ViewTime", s.time);
  st.numbers("CameraPosition", {eye.x, eye.y, eye.z});
  st.numbers("CameraFocalPoint", {centre.x, centre.y, centre.z});
  st.numbers("CameraViewUp", {0, 1, 0});  // the scenes' gravity is along -y
  st.number("CameraViewAngle", 30);
  st.number("CameraParallelScale", radius);
  st.numbers("CenterOfRotation", {centre.x, centre.y, centre.z});
  st.number("UseColorPaletteForBackground", 0);
  st.numbers("Background", {0.32, 0.34, 0.43});
  st.number("OrientationAxesVisibility", 1);
  st.end();
  // The GUI shows views that a layout holds.
  st.begin("misc", "ViewLayout", kLayout, 20);
  st.raw("      <Layout number_of_elements=\"1\">\n        <Item direction=\"0\" fraction=\"0.5\" view=\"" +
         std::to_string(kView) + "\"/>\n      </Layout>\n");
  st.end();

  // The names the pipeline browser shows and ParaView finds proxies by.
  auto collection = [&](const char* name, const std::vector<std::pair<int, std::string>>& items) {
    st.raw(std::string("    <ProxyCollection name=\"") + name + "\">\n");
    for (const auto& [id, label] : items)
      st.raw("      <Item id=\"" + std::to_string(id) + "\" name=\"" + xml_escape(label) + "\"/>\n");
    st.raw("    </ProxyCollection>\n");
  };
  std::vector<std::pair<int, std::string>> sources{{kParticles, "particles"}, {kSpeed, "speed"}, {kDomain, "domain"}};
  std::vector<std::pair<int, std::string>> shown_names{
      {kParticlesShown, "particles shown"}, {kDomainShown, "domain shown"}, {kSpeedBar, "speed legend"}};
  std::vector<std::pair<int, std::string>> luts{{kSpeedLut, "speed.PVLookupTable"}},
      opacities{{kSpeedOpacity, "speed.PiecewiseFunction"}};
  if (surface) {
    // Not "surface": ParaView renames a reader named after its file's stem.
    sources.emplace_back(kSurface, "liquid surface");
    shown_names.emplace_back(kSurfaceShown, "surface shown");
  }
  if (grid) {
    sources.emplace_back(kGrid, "grid");
    shown_names.emplace_back(kGridShown, "grid shown");
    luts.emplace_back(kGridLut, s.grid_field + ".PVLookupTable");
    opacities.emplace_back(kGridOpacity, s.grid_field + ".PiecewiseFunction");
  }
  collection("animation", {{kAnimation, "AnimationScene1"}, {kTimeCue, "TimeAnimationCue1"}});
  collection("layouts", {{kLayout, "Layout #1"}});
  collection("lookup_tables", luts);
  collection("piecewise_functions", opacities);
  collection("representations", shown_names);
  collection("scalar_bars", {{kSpeedBar, "speed legend"}});
  collection("sources", sources);
  collection("timekeeper", {{kTimeKeeper, "TimeKeeper1"}});
  collection("views", {{kView, "RenderView1"}});
  st.raw("  </ServerManagerState>\n</GenericParaViewApplication>\n");
  return st.done();
}

}  // namespace ghostflip::io
