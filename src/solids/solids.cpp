#include "src/solids/solids.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace ghostflip::solids {

using grid::face_stagger;
using grid::for_each;
using grid::Stagger;

namespace {
// An impulsive start (full speed at t = 0) is an infinite acceleration: the
// pressure that sets the liquid moving grows as 1 / dt and with it the jets
// at the free surface beside the solid (the paper-size stirring box threw
// particles at 18 m/s from a 1.9 m/s paddle within 4 ms).
constexpr const char* kRampHelp =
    "time over which velocity and angular_velocity grow smoothly from 0 (smoothstep, s; 0: at full speed from t = 0)";

/// Whether a solid moves: the loader's list of moving solids and the
/// time step's thinnest moving solid ask the same question.
bool moves(const SolidBox& b) {
  return norm(b.velocity) > 0 || norm(b.angular_velocity) > 0 || b.keyframes.size() > 1;
}
bool moves(const SolidSphere& s) {
  return norm(s.velocity) > 0;
}
/// Corner c (bits x, y, z: 0 lo, 1 hi) of box b in its body frame.
Vec3 corner(const SolidBox& b, int c) {
  return {(c & 1) ? b.hi.x : b.lo.x, (c & 2) ? b.hi.y : b.lo.y, (c & 4) ? b.hi.z : b.lo.z};
}
}  // namespace

double ramp_factor(double t, double T) {
  if (T <= 0 || t >= T) return 1;
  const double x = std::max(t, 0.0) / T;
  return x * x * (3 - 2 * x);
}

double ramp_distance(double t, double T) {
  if (T <= 0) return t;
  if (t >= T) return t - 0.5 * T;
  const double x = std::max(t, 0.0) / T;
  return T * x * x * x * (1 - 0.5 * x);
}

SolidParams parse_solids(const config::Table& root) {
  SolidParams out;
  const auto solid = root.table("solid", "solids in the domain (the container walls are always there)");
  if (!solid) return out;
  const Vec3 zero{}, up{0, 1, 0};
  const config::Range speed{-1e3, 1e3}, spin{-1e4, 1e4}, place{-1e6, 1e6};
  for (const config::Table& b : solid->tables("box", "a solid box; it moves only with effect \"moving_solids\"")) {
    SolidBox sb;
    sb.lo = b.vec3("min", std::nullopt, "lower corner at t = 0 (m)", place);
    sb.hi = b.vec3("max", std::nullopt, "upper corner at t = 0 (m)", place);
    for (int a = 0; a < 3; ++a) b.require(sb.lo[a] < sb.hi[a], "max", "greater than min on every axis");
    sb.velocity = b.vec3("velocity", zero, "translation velocity (m/s)", speed);
    sb.angular_velocity = b.vec3("angular_velocity", zero, "rotation rate about the pivot (rad/s)", spin);
    sb.pivot = b.vec3("pivot", 0.5 * (sb.lo + sb.hi), "centre of rotation (default the box's centre, m)", place);
    sb.ramp = b.number("ramp", 0.0, {0, 1e6}, kRampHelp);
    // The box's corners turn about the pivot: their speed is what the time
    // step must resolve (a pivot at 1e300 m hung the run).
    double reach = 0;
    for (int c = 0; c < 8; ++c) {
      const Vec3 corner{(c & 1) ? sb.hi.x : sb.lo.x, (c & 2) ? sb.hi.y : sb.lo.y, (c & 4) ? sb.hi.z : sb.lo.z};
      reach = std::max(reach, norm(corner - sb.pivot));
    }
    b.require(norm(sb.velocity) + norm(sb.angular_velocity) * reach <= speed.hi, "angular_velocity",
              "corners moving at most " + std::to_string(static_cast<int>(speed.hi)) +
                  " m/s about the pivot (velocity + angular_velocity x distance to the pivot)");
    sb.axis = b.vec3("axis", up, "default rotation axis of the keyframes", speed);
    b.require(norm(sb.axis) > 0, "axis", "a non-zero vector");
    if (norm(sb.axis) > 0) sb.axis = (1.0 / norm(sb.axis)) * sb.axis;
    for (const config::Table& k :
         b.tables("keyframes",
                  "a keyframed path instead of velocity/angular_velocity; between keyframes of "
                  "different axes the orientation turns the shortest way at a constant rate")) {
      SolidKeyframe key;
      key.time = k.number("time", std::nullopt, {0, 1e6}, "time of the keyframe (s)");
      key.offset = k.vec3("offset", zero, "translation from the t = 0 placement (m)", speed);
      key.angle = k.number("angle", 0.0, {-1e6, 1e6}, "rotation about the axis (degrees)") * M_PI / 180;
      key.axis = k.vec3("axis", sb.axis, "rotation axis (default the box's axis)", speed);
      k.require(norm(key.axis) > 0, "axis", "a non-zero vector");
      if (norm(key.axis) > 0) key.axis = (1.0 / norm(key.axis)) * key.axis;
      k.require(sb.keyframes.empty() || key.time > sb.keyframes.back().time, "time", "later than the keyframe before");
      sb.keyframes.push_back(key);
    }
    const bool driven = norm(sb.velocity) > 0 || norm(sb.angular_velocity) > 0;
    b.require(sb.keyframes.empty() || !driven, "keyframes", "either keyframes or velocity/angular_velocity, not both");
    b.require(sb.keyframes.empty() || sb.ramp == 0, "ramp", "0 with keyframes (they give the speeds themselves)");
    if (moves(sb)) out.moving.push_back(b.name());
    out.boxes.push_back(sb);
  }
  for (const config::Table& b : solid->tables("sphere", "a solid sphere; it moves only with \"moving_solids\"")) {
    SolidSphere ss;
    ss.center = b.vec3("center", std::nullopt, "centre at t = 0 (m)", place);
    ss.radius = b.number("radius", std::nullopt, config::positive(1e6), "radius (m)");
    ss.velocity = b.vec3("velocity", zero, "translation velocity (m/s)", speed);
    ss.ramp = b.number("ramp", 0.0, {0, 1e6}, kRampHelp);
    if (moves(ss)) out.moving.push_back(b.name());
    out.spheres.push_back(ss);
  }
  return out;
}

SolidGeometry::SolidGeometry(const SolidParams& params, const grid::GridGeometry& grid, bool moving)
    : size_(grid.size()), dx_(grid.dx), boxes_(params.boxes), spheres_(params.spheres), moving_(moving) {
  if (!moving_)  // static scenes ignore the motion keys (the loader has rejected them)
    for (auto& b : boxes_) {
      b.velocity = b.angular_velocity = Vec3{};
      b.keyframes.clear();
    }
  set_time(0);
}

void SolidGeometry::set_time(double t) {
  // The boxes' placement at t, computed once: every distance query (per
  // particle, per face corner) then only applies it.
  t_ = moving_ ? t : 0.0;
  now_.clear();
  bounds_now_.clear();
  for (const auto& b : boxes_) {
    now_.push_back(motion(b, t_));
    Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    for (int c = 0; c < 8; ++c) {
      const Vec3 x = from_body(b, now_.back(), corner(b, c));
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], x[a]);
        hi[a] = std::max(hi[a], x[a]);
      }
    }
    bounds_now_.emplace_back(lo, hi);
  }
}

namespace {
/// v rotated about the unit vector k by the angle whose cosine and sine are
/// c and s (Rodrigues' formula).
Vec3 rotate(const Vec3& v, const Vec3& k, double c, double s) {
  if (s == 0 && c == 1) return v;
  return c * v + s * cross(k, v) + (1 - c) * dot(k, v) * k;
}

/// Unit quaternions (w, v) for keyframe orientations.
struct Quat {
  double w = 1;
  Vec3 v;
  static Quat axis_angle(const Vec3& k, double a) { return {std::cos(a / 2), std::sin(a / 2) * k}; }
  Quat conj() const { return {w, -1.0 * v}; }
  Quat operator*(const Quat& b) const { return {w * b.w - dot(v, b.v), w * b.v + b.w * v + cross(v, b.v)}; }
  /// The rotation as (unit axis, angle in [0, 2 pi)).
  std::pair<Vec3, double> to_axis_angle() const {
    const double s = norm(v);
    if (s < 1e-300) return {Vec3{0, 1, 0}, 0.0};
    return {(1.0 / s) * v, 2 * std::atan2(s, w)};
  }
};

/// Rotation taking keyframe f0's orientation to f1's, the shortest way:
/// world axis and angle in [0, pi].
std::pair<Vec3, double> relative_rotation(const SolidKeyframe& f0, const SolidKeyframe& f1) {
  Quat r = Quat::axis_angle(f1.axis, f1.angle) * Quat::axis_angle(f0.axis, f0.angle).conj();
  if (r.w < 0) r = {-r.w, -1.0 * r.v};
  return r.to_axis_angle();
}

bool same_axis(const SolidKeyframe& a, const SolidKeyframe& b) {
  return norm(a.axis - b.axis) < 1e-12;
}
}  // namespace

SolidGeometry::Motion SolidGeometry::motion(const SolidBox& b, double t) {
  // The rotation's cosine and sine once per placement: every distance query
  // (per particle, per grid node) then only multiplies.
  Motion m = placement(b, t);
  m.cos_angle = std::cos(m.angle);
  m.sin_angle = std::sin(m.angle);
  return m;
}

SolidGeometry::Motion SolidGeometry::placement(const SolidBox& b, double t) {
  // x(t) = pivot + T(t) + R(k, angle(t)) (x(0) - pivot)
  Motion m;
  if (!b.keyframes.empty()) {
    const auto& f = b.keyframes;
    if (t <= f.front().time || f.size() == 1 || t >= f.back().time) {
      const SolidKeyframe& k = t >= f.back().time ? f.back() : f.front();
      m.translation = k.offset;
      m.axis = k.axis;
      m.angle = k.angle;
      return m;
    }
    size_t i = 1;
    while (f[i].time < t) ++i;
    const SolidKeyframe &f0 = f[i - 1], &f1 = f[i];
    const double span = f1.time - f0.time, s = (t - f0.time) / span;
    m.translation = f0.offset + s * (f1.offset - f0.offset);
    m.velocity = (1.0 / span) * (f1.offset - f0.offset);
    if (same_axis(f0, f1)) {  // linear in the angle: turns of any size
      m.axis = f0.axis;
      m.angle = f0.angle + s * (f1.angle - f0.angle);
      m.angular_velocity = ((f1.angle - f0.angle) / span) * f0.axis;
    } else {  // slerp: q(t) = R(u, s theta) q0, angular velocity theta / span about u
      const auto [u, theta] = relative_rotation(f0, f1);
      const auto [k, a] = (Quat::axis_angle(u, s * theta) * Quat::axis_angle(f0.axis, f0.angle)).to_axis_angle();
      m.axis = k;
      m.angle = a;
      m.angular_velocity = (theta / span) * u;
    }
    return m;
  }
  const double w = norm(b.angular_velocity);
  m.axis = w > 0 ? (1.0 / w) * b.angular_velocity : Vec3{0, 1, 0};
  const double moved = ramp_distance(t, b.ramp), rate = ramp_factor(t, b.ramp);
  m.angle = w * moved;
  m.translation = moved * b.velocity;
  m.velocity = rate * b.velocity;
  m.angular_velocity = rate * b.angular_velocity;
  return m;
}

Vec3 SolidGeometry::to_body(const SolidBox& b, const Motion& m, const Vec3& x) {
  return b.pivot + rotate(x - b.pivot - m.translation, m.axis, m.cos_angle, -m.sin_angle);
}

Vec3 SolidGeometry::from_body(const SolidBox& b, const Motion& m, const Vec3& xb) {
  return b.pivot + m.translation + rotate(xb - b.pivot, m.axis, m.cos_angle, m.sin_angle);
}

double SolidGeometry::box_body_distance(const SolidBox& b, const Vec3& xb) {
  Vec3 q;
  double inside = -1e30;
  for (int a = 0; a < 3; ++a) {
    const double c = 0.5 * (b.lo[a] + b.hi[a]), h = 0.5 * (b.hi[a] - b.lo[a]);
    q[a] = std::abs(xb[a] - c) - h;
    inside = std::max(inside, q[a]);
  }
  const Vec3 out{std::max(q.x, 0.0), std::max(q.y, 0.0), std::max(q.z, 0.0)};
  return norm(out) + std::min(inside, 0.0);
}

double SolidGeometry::box_distance(size_t i, const Vec3& x) const {
  // Exact box distance in the body frame (rigid motion keeps distances):
  // outside part and (negative) inside part.
  return box_body_distance(boxes_[i], to_body(boxes_[i], now_[i], x));
}

namespace {
/// The largest fraction s of the path a -> b (a outside, b inside) with
/// dist(a + s (b - a)) >= margin, by bisection: where the particle entered.
template <class D>
double entry(const Vec3& a, const Vec3& b, double margin, D&& dist) {
  double lo = 0, hi = 1;
  for (int it = 0; it < 40; ++it) {
    const double mid = 0.5 * (lo + hi);
    (dist(a + mid * (b - a)) >= margin ? lo : hi) = mid;
  }
  return lo;
}
}  // namespace

bool SolidGeometry::project_out_moving(Vec3& x1, const Vec3& x0, double t0, double margin) const {
  if (!moving_) return project_out(x1, margin);
  // In a solid's own frame it stands still and the particle moved from xb0
  // (outside: it was outside at t0) to xb1; the particle goes back along
  // that path to where it entered, plus the margin: it stays on the side it
  // came from, whatever the solid's speed, thickness or round-off near its
  // medial plane, where the distance gradient is undefined.
  for (size_t i = 0; i < boxes_.size(); ++i) {
    if (outside_bounds(i, x1, margin)) continue;  // farther than the margin from the box
    const SolidBox& b = boxes_[i];
    const Motion& m1 = now_[i];
    const Vec3 xb1 = to_body(b, m1, x1);
    if (box_body_distance(b, xb1) >= margin) continue;
    const Vec3 xb0 = to_body(b, motion(b, t0), x0);
    if (box_body_distance(b, xb0) >= margin) {
      const double s = entry(xb0, xb1, margin, [&](const Vec3& y) { return box_body_distance(b, y); });
      x1 = from_body(b, m1, xb0 + s * (xb1 - xb0));
      continue;
    }
    // It started inside (within the margin): out through the nearest face
    // that is not pressed against a container wall (a box standing on the
    // floor has no exit through its bottom).
    Vec3 xb = xb1;
    double best = 1e300;
    int axis = -1;
    bool upper = false;
    for (int a = 0; a < 3; ++a)
      for (const bool up : {false, true}) {
        Vec3 fc = 0.5 * (b.lo + b.hi);
        fc[a] = up ? b.hi[a] : b.lo[a];
        const Vec3 w = from_body(b, m1, fc);
        bool on_wall = false;
        for (int k = 0; k < 3; ++k) on_wall = on_wall || w[k] <= margin || w[k] >= size_[k] - margin;
        const double d = up ? b.hi[a] - xb[a] : xb[a] - b.lo[a];
        if (!on_wall && d < best) {
          best = d;
          axis = a;
          upper = up;
        }
      }
    if (axis >= 0) {
      xb[axis] = upper ? b.hi[axis] + margin : b.lo[axis] - margin;
      x1 = from_body(b, m1, xb);
    }
  }
  for (const auto& sp : spheres_) {
    const Vec3 xb1 = x1 - centre(sp, t_), xb0 = x0 - centre(sp, t0);  // the sphere's frame
    auto dist = [&](const Vec3& y) { return norm(y) - sp.radius; };
    if (dist(xb1) >= margin || dist(xb0) < margin) continue;
    x1 = centre(sp, t_) + xb0 + entry(xb0, xb1, margin, dist) * (xb1 - xb0);
  }
  return project_out(x1, margin);  // the container walls (and anything else)
}

double SolidGeometry::solid_distance(const Vec3& x) const {
  double d = 1e30;
  for (size_t i = 0; i < boxes_.size(); ++i) d = std::min(d, box_distance(i, x));
  for (const auto& s : spheres_) d = std::min(d, norm(x - centre(s, t_)) - s.radius);
  return d;
}

Vec3 SolidGeometry::velocity(const Vec3& x) const {
  if (!moving_) return {};
  double best = 1e30;
  Vec3 v;
  for (size_t i = 0; i < boxes_.size(); ++i) {
    const double d = box_distance(i, x);
    if (d < best) {
      best = d;
      const Motion& m = now_[i];
      v = m.velocity + cross(m.angular_velocity, x - (boxes_[i].pivot + m.translation));
    }
  }
  for (const auto& s : spheres_) {
    const double d = norm(x - centre(s, t_)) - s.radius;
    if (d < best) {
      best = d;
      v = ramp_factor(t_, s.ramp) * s.velocity;
    }
  }
  return v;
}

double SolidGeometry::thinnest_moving() const {
  double t = std::numeric_limits<double>::infinity();
  if (!moving_) return t;
  for (const auto& b : boxes_)
    if (moves(b)) t = std::min({t, b.hi.x - b.lo.x, b.hi.y - b.lo.y, b.hi.z - b.lo.z});
  for (const auto& s : spheres_)
    if (moves(s)) t = std::min(t, 2 * s.radius);
  return t;
}

double SolidGeometry::max_speed() const {
  if (!moving_) return 0;
  double vmax = 0;
  for (const auto& b : boxes_) {
    // A rigid motion's speed is convex in the position, so a corner is the
    // fastest point. Turning at a constant angular_velocity, a corner keeps
    // its distance from the axis: |omega x r| is its speed at every t, and
    // the translation adds at most |velocity| (the full distance to the
    // pivot instead made the paper's paddle, 0.3 m from its axis but 0.43 m
    // from its pivot, take 1.4x the substeps it needs).
    double r = 0, spin = 0;  // farthest corner from the pivot; the fastest corner's turning speed
    for (int c = 0; c < 8; ++c) {
      const Vec3 x = corner(b, c);
      r = std::max(r, norm(x - b.pivot));
      spin = std::max(spin, norm(cross(b.angular_velocity, x - b.pivot)));
    }
    vmax = std::max(vmax, norm(b.velocity) + spin);
    for (size_t i = 1; i < b.keyframes.size(); ++i) {  // the fastest keyframe segment
      const auto &f0 = b.keyframes[i - 1], &f1 = b.keyframes[i];
      const double span = f1.time - f0.time;
      const double turn = same_axis(f0, f1) ? std::abs(f1.angle - f0.angle) : relative_rotation(f0, f1).second;
      vmax = std::max(vmax, norm(f1.offset - f0.offset) / span + turn / span * r);
    }
  }
  for (const auto& s : spheres_) vmax = std::max(vmax, norm(s.velocity));
  return vmax;
}

void SolidGeometry::bounds(Vec3& lo, Vec3& hi) const {
  lo = Vec3{1e300, 1e300, 1e300};
  hi = Vec3{-1e300, -1e300, -1e300};
  auto grow = [&](const Vec3& x) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], x[a]);
      hi[a] = std::max(hi[a], x[a]);
    }
  };
  for (const auto& [blo, bhi] : bounds_now_) {
    grow(blo);
    grow(bhi);
  }
  for (const auto& s : spheres_) {
    const Vec3 c = centre(s, t_), r{s.radius, s.radius, s.radius};
    grow(c - r);
    grow(c + r);
  }
}

Box3i SolidGeometry::node_range(double dx, int grow, const Box3i& clip) const {
  Vec3 lo, hi;
  bounds(lo, hi);
  Box3i r = clip;
  for (int a = 0; a < 3; ++a) {
    r.lo[a] = std::max(r.lo[a], static_cast<int>(std::max(std::floor(lo[a] / dx), -1e9)) - grow);
    r.hi[a] = std::min(r.hi[a], static_cast<int>(std::min(std::ceil(hi[a] / dx), 1e9)) + grow + 1);
    r.hi[a] = std::max(r.hi[a], r.lo[a]);
  }
  return r;
}

double SolidGeometry::distance(const Vec3& x) const {
  double d = solid_distance(x);
  for (int a = 0; a < 3; ++a) d = std::min({d, x[a], size_[a] - x[a]});
  return d;
}

Vec3 SolidGeometry::solid_gradient(const Vec3& x) const {
  return central_difference(x, [this](const Vec3& y) { return solid_distance(y); });
}

Vec3 SolidGeometry::gradient(const Vec3& x) const {
  return central_difference(x, [this](const Vec3& y) { return distance(y); });
}

bool SolidGeometry::project_out(Vec3& x, double margin) const {
  // Most particles are clear of every wall and of every solid's bounds:
  // then distance(x) >= margin, as the loop would find.
  bool clear = true;
  for (int a = 0; a < 3 && clear; ++a) clear = x[a] >= margin && size_[a] - x[a] >= margin;
  for (size_t i = 0; i < boxes_.size() && clear; ++i) clear = outside_bounds(i, x, margin);
  for (size_t i = 0; i < spheres_.size() && clear; ++i)
    clear = norm(x - centre(spheres_[i], t_)) - spheres_[i].radius >= margin;
  if (clear) return true;
  for (int it = 0; it < 4; ++it) {
    const double d = distance(x);
    if (d >= margin) return true;
    Vec3 g = gradient(x);
    const double gn = norm(g);
    if (gn < 1e-12) break;
    x += ((margin - d) / gn) * (g * (1.0 / gn));
  }
  return distance(x) >= margin * 0.5;
}

namespace {
/// Fraction of the segment from a to b where phi <= 0, phi linear along it.
/// The solid's surface itself (phi = 0) counts as solid: a face that lies on
/// the surface of a solid (a grid-aligned box) separates the fluid from the
/// solid and must be closed, not open to a cell that has no pressure unknown.
double fraction_inside(double a, double b) {
  if (a <= 0 && b <= 0) return 1;
  if (a <= 0) return a / (a - b);
  if (b <= 0) return b / (b - a);
  return 0;
}
}  // namespace

double fraction_inside(double bl, double br, double tr, double tl) {
  // Marching squares on the corner values: the inside region is a polygon
  // cut by the zero crossings on the edges.
  double c[4] = {bl, br, tr, tl};
  const int inside = (bl <= 0) + (br <= 0) + (tr <= 0) + (tl <= 0);
  auto rotate_until = [&](auto pred) {
    for (int r = 0; r < 4 && !pred(); ++r) std::rotate(c, c + 1, c + 4);
  };
  switch (inside) {
    case 4:
      return 1;
    case 0:
      return 0;
    case 1: {  // one inside corner: a triangle
      rotate_until([&] { return c[0] <= 0; });
      return 0.5 * fraction_inside(c[0], c[1]) * fraction_inside(c[0], c[3]);
    }
    case 3: {  // one outside corner: one minus a triangle
      rotate_until([&] { return c[0] > 0; });
      return 1 - 0.5 * (1 - fraction_inside(c[0], c[1])) * (1 - fraction_inside(c[0], c[3]));
    }
    default: {  // two inside corners
      rotate_until([&] { return c[0] <= 0 && (c[1] <= 0 || c[2] <= 0); });
      if (c[1] <= 0)  // adjacent: a trapezoid
        return 0.5 * (fraction_inside(c[0], c[3]) + fraction_inside(c[1], c[2]));
      // Diagonal: the centre value decides whether the inside corners connect.
      const double mid = 0.25 * (c[0] + c[1] + c[2] + c[3]);
      if (mid <= 0)
        return 1 - 0.5 * (1 - fraction_inside(c[0], c[1])) * (1 - fraction_inside(c[2], c[1])) -
               0.5 * (1 - fraction_inside(c[0], c[3])) * (1 - fraction_inside(c[2], c[3]));
      return 0.5 * fraction_inside(c[0], c[1]) * fraction_inside(c[0], c[3]) +
             0.5 * fraction_inside(c[2], c[1]) * fraction_inside(c[2], c[3]);
    }
  }
}

FaceWeights compute_face_weights(const SolidGeometry& solids, const Decomposition& dec) {
  FaceWeights result(dec.geometry().cells);
  if (!solids.has_solids()) return result;
  const double dx = dec.geometry().dx;
  const Index3& n = dec.geometry().cells;
  // The solid distance at every grid node that is a corner of a held face,
  // once: each node is a corner of twelve faces (four per axis). With moving
  // solids this runs every substep.
  Box3i nodes = dec.ghosted(face_stagger(0));
  for (int a = 0; a < 3; ++a) {
    const Box3i g = dec.ghosted(face_stagger(a));
    for (int d = 0; d < 3; ++d) {
      nodes.lo[d] = std::min(nodes.lo[d], g.lo[d]);
      nodes.hi[d] = std::max(nodes.hi[d], g.hi[d] + 1);
    }
  }
  // Only nodes near the solids' bounding box need the distance: a face with
  // a corner in a solid (distance <= 0: inside the box's node range) has its
  // other corners at most one node further along each axis. Every other face
  // has no corner in a solid, so it is open (fraction 0) and keeps the
  // weight 1 it is made with; only the faces whose four corners lie in that
  // range are computed. The weights are those of the full pass, bit for bit
  // (test FaceWeightsNearTheSolidsOnlyAreThoseOfTheFullPass); a pool 12
  // cells deep under a 180^3 box with a paddle in it evaluated the paddle's
  // distance at every node of the box each substep.
  const Box3i near = solids.node_range(dx, 1, nodes);
  grid::BasicField<double> dist(Stagger::Cell, near, near);  // indexed by node (the Stagger is unused)
  for_each(near, [&](int i, int j, int k) { dist(i, j, k) = solids.solid_distance({i * dx, j * dx, k * dx}); });
  std::array<grid::BasicField<float>, 3> w;
  for (int a = 0; a < 3; ++a) {
    const Stagger s = face_stagger(a);
    w[a] = dec.make_field<float>(s, 1.0f);
    const Box3i& fb = w[a].ghosted();
    for (const int wall : {0, n[a]}) {  // the container walls: closed
      Box3i plane = fb;
      plane.lo[a] = std::max(fb.lo[a], wall);
      plane.hi[a] = std::min(fb.hi[a], wall + 1);
      for_each(plane, [&](int i, int j, int k) { w[a](i, j, k) = 0.0f; });
    }
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    Box3i faces = fb;  // faces with all four corners in `near`
    for (int d = 0; d < 3; ++d) {
      faces.lo[d] = std::max(faces.lo[d], near.lo[d]);
      faces.hi[d] = std::min(faces.hi[d], d == a ? near.hi[d] : near.hi[d] - 1);
    }
    faces.lo[a] = std::max(faces.lo[a], 1);  // not the walls
    faces.hi[a] = std::min(faces.hi[a], n[a]);
    const long long db = dist.stride(b), dc = dist.stride(c);
    for_each(faces, [&](int i, int j, int k) {
      // Corners of the face, counter-clockwise in the (b, c) plane.
      const double* d = dist.data() + dist.at(i, j, k);
      const double solid = fraction_inside(d[0], d[db], d[db + dc], d[dc]);
      w[a](i, j, k) = static_cast<float>(std::clamp(1.0 - solid, 0.0, 1.0));
    });
  }
  result.store(std::move(w));
  return result;
}

}  // namespace ghostflip::solids
