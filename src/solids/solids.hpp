#pragma once
// Solid geometry by signed distance: the container (the domain box) and the
// scene's boxes and spheres ([[solid.box]], [[solid.sphere]]), the fractional
// face weights of the variational boundary (Batty, Bertails & Bridson 2007),
// and projection of particles out of solids. Boxes and spheres move only with
// the effect moving_solids (flip/moving_solids.hpp updates the geometry).
#include <algorithm>
#include <array>
#include <string>
#include <utility>
#include <vector>

#include "decomposition/decomposition.hpp"
#include "src/config/config.hpp"
#include "src/grid/geometry.hpp"

namespace ghostflip::solids {

using core::Box3i;
using core::Index3;
using core::Vec3;
using decomposition::Decomposition;

/// A placement of a keyframed box.
struct SolidKeyframe {
  double time = 0;
  Vec3 offset;         ///< translation from the t = 0 placement (m)
  double angle = 0;    ///< rotation about `axis` through the box's pivot (radians)
  Vec3 axis{0, 1, 0};  ///< unit vector; default the box's `axis`
};
/// A solid box, axis-aligned at t = 0; with the effect moving_solids it
/// translates with `velocity` and rotates with `angular_velocity` (rad/s,
/// right-handed about its direction) about `pivot` (default: the centre), or
/// follows keyframes (held before the first and after the last): the offset
/// linear between keyframes; the orientation R(axis, angle) of each keyframe,
/// linear in the angle where two keyframes share an axis (several turns
/// possible), else the shortest rotation between them at constant rate (slerp).
struct SolidBox {
  Vec3 lo, hi;
  Vec3 velocity, angular_velocity, pivot;
  double ramp = 0;  ///< s: velocity and angular_velocity reached smoothly over this time (0: at t = 0)
  std::vector<SolidKeyframe> keyframes;
  Vec3 axis{0, 1, 0};
};
/// A solid sphere; with moving_solids it translates with `velocity`.
struct SolidSphere {
  Vec3 center;
  double radius = 0;
  Vec3 velocity;
  double ramp = 0;  ///< as SolidBox::ramp
};

/// The fraction of its velocity a solid with ramp time T has at t: the
/// smoothstep 3 x^2 - 2 x^3 of x = t / T (1 from T on, and for T = 0), so
/// that its acceleration stays finite and starts from 0.
double ramp_factor(double t, double T);
/// The time integral of ramp_factor from 0 to t: a solid at constant
/// velocity v has moved v ramp_distance(t, T) (T (x^3 - x^4 / 2) while
/// ramping, t - T / 2 after).
double ramp_distance(double t, double T);

/// The scene's solids ([[solid.box]], [[solid.sphere]]).
struct SolidParams {
  std::vector<SolidBox> boxes;
  std::vector<SolidSphere> spheres;
  /// Keys ("solid.box[0]") of the solids that move: the scene loader
  /// requires the effect moving_solids for them, and that one checks that
  /// something moves.
  std::vector<std::string> moving;
};
/// Reads [solid] (absent: no solids). Throws core::InputError.
SolidParams parse_solids(const config::Table& root);

class SolidGeometry {
 public:
  /// moving: the effect moving_solids runs (else every motion key is ignored).
  SolidGeometry(const SolidParams& params, const grid::GridGeometry& grid, bool moving);
  /// Signed distance to the solids alone, positive in free space, negative inside a solid.
  double solid_distance(const Vec3& x) const;
  /// Signed distance to everything a particle must avoid (solids and the domain walls).
  double distance(const Vec3& x) const;
  /// Moves x out of every solid and into the domain, at least `margin` from
  /// walls and solids, along the distance gradient. Returns false when it could
  /// not (the caller then keeps the last valid position).
  bool project_out(Vec3& x, double margin) const;
  bool has_solids() const { return !boxes_.empty() || !spheres_.empty(); }
  /// The solid's local planes that support a particle at x: calls f(d, n)
  /// for every container wall within h of x and, where a solid is within h,
  /// for the tangent plane of the nearest one (its distance gradient), with
  /// d >= 0 the distance from x to the plane and n the unit normal pointing
  /// out of the solid. The solid lies where (y - x) . n < -d. Not collective.
  template <class F>
  void support_planes(const Vec3& x, double h, F&& f) const {
    for (int a = 0; a < 3; ++a) {
      Vec3 n;
      if (x[a] < h) {
        n[a] = 1;
        f(std::max(x[a], 0.0), n);
      }
      if (size_[a] - x[a] < h) {
        n = Vec3{};
        n[a] = -1;
        f(std::max(size_[a] - x[a], 0.0), n);
      }
    }
    if (!has_solids()) return;
    const double d = solid_distance(x);
    if (d >= h) return;
    const Vec3 g = solid_gradient(x);
    const double gn = norm(g);
    if (gn > 0) f(std::max(d, 0.0), (1.0 / gn) * g);
  }

  /// Moving solids (effect moving_solids): the geometry at time t, rigidly
  /// moved from its t = 0 placement (boxes translate and rotate about their
  /// pivot, spheres translate).
  void set_time(double t);
  double time() const { return t_; }
  bool moving() const { return moving_; }
  /// project_out for a particle that moved from x0 (outside the solids at
  /// time t0) to x1 while the solids moved from t0 to time(): if x1 is inside
  /// a moving solid it goes back along its path, as seen from the solid, to
  /// where it entered; it never crosses a wall, however thin. Then the walls.
  /// Without moving solids it is project_out(x1, margin).
  bool project_out_moving(Vec3& x1, const Vec3& x0, double t0, double margin) const;
  /// Velocity of the solid nearest to x (0 without moving solids).
  Vec3 velocity(const Vec3& x) const;
  /// Largest speed of any point of any solid (for the time step).
  double max_speed() const;
  /// The thickness of the thinnest moving solid (m): a box's smallest
  /// extent, a sphere's diameter; infinity where nothing moves. How far a
  /// solid may move in a substep without a particle passing through it.
  double thinnest_moving() const;
  /// A box holding every solid where it is at time() (lo > hi without solids).
  void bounds(Vec3& lo, Vec3& hi) const;
  /// The grid nodes (index i at i dx) spanning bounds(), grown by `grow`
  /// nodes on each side and cut to `clip` (empty where they do not meet).
  /// Every cell whose centre lies in a solid is in it with grow 0, every
  /// node and face corner of a face that a solid cuts with grow 1. The
  /// passes that only matter near the solids visit this box, not the rank's.
  Box3i node_range(double dx, int grow, const Box3i& clip) const;

 private:
  /// Gradients of distance and solid_distance.
  Vec3 gradient(const Vec3& x) const;
  Vec3 solid_gradient(const Vec3& x) const;
  /// Central differences of d at x, step 1e-3 dx.
  template <class D>
  Vec3 central_difference(const Vec3& x, D&& d) const {
    const double h = 1e-3 * dx_;
    Vec3 g;
    for (int a = 0; a < 3; ++a) {
      Vec3 p = x, m = x;
      p[a] += h;
      m[a] -= h;
      g[a] = (d(p) - d(m)) / (2 * h);
    }
    return g;
  }
  /// A box's rigid motion at time t: x(t) = pivot + translation + R(axis,
  /// angle) (x(0) - pivot), and its velocity (linear, angular).
  struct Motion {
    Vec3 translation, axis{0, 1, 0}, velocity, angular_velocity;
    double angle = 0, cos_angle = 1, sin_angle = 0;
  };
  /// The motion at t, its cosine and sine included; placement() without them.
  static Motion motion(const SolidBox& b, double t);
  static Motion placement(const SolidBox& b, double t);
  /// x in the frame of box b at t = 0 (its motion m undone), and back.
  static Vec3 to_body(const SolidBox& b, const Motion& m, const Vec3& x);
  static Vec3 from_body(const SolidBox& b, const Motion& m, const Vec3& xb);
  static double box_body_distance(const SolidBox& b, const Vec3& xb);
  /// Distance to box i where it is at time().
  double box_distance(size_t i, const Vec3& x) const;
  static Vec3 centre(const SolidSphere& s, double t) { return s.center + ramp_distance(t, s.ramp) * s.velocity; }
  Vec3 size_;
  double dx_;
  std::vector<SolidBox> boxes_;
  std::vector<SolidSphere> spheres_;
  bool moving_ = false;
  double t_ = 0;
  std::vector<Motion> now_;  ///< each box's motion at t_
  /// Each box's axis-aligned bounds at t_: a point more than a margin
  /// outside them is more than the margin from the box, which settles most
  /// particles' push-out tests without the box's frame.
  std::vector<std::pair<Vec3, Vec3>> bounds_now_;
  bool outside_bounds(size_t i, const Vec3& x, double margin) const {
    const auto& [lo, hi] = bounds_now_[i];
    return x.x < lo.x - margin || x.y < lo.y - margin || x.z < lo.z - margin || x.x > hi.x + margin ||
           x.y > hi.y + margin || x.z > hi.z + margin;
  }
};

/// Open fraction of each MAC face (1 = fully fluid, 0 = closed), for the
/// variational pressure boundary. Domain boundary faces are closed walls.
/// Stored (on the whole ghosted box, so no halo exchange is needed) only when
/// the scene has solids; without them the weight is 0 on the walls and 1
/// elsewhere and costs no memory.
class FaceWeights {
 public:
  FaceWeights() = default;
  explicit FaceWeights(const Index3& cells) : cells_(cells) {}
  float operator()(int a, int i, int j, int k) const {
    if (stored_) return w_[a](i, j, k);
    const int idx = a == 0 ? i : (a == 1 ? j : k);
    return idx == 0 || idx == cells_[a] ? 0.0f : 1.0f;
  }
  /// The stored weights of axis a, or null where none are stored (no
  /// solids: every face open but the container walls').
  const grid::BasicField<float>* stored(int a) const { return stored_ ? &w_[a] : nullptr; }
  void store(std::array<grid::BasicField<float>, 3> w) {
    w_ = std::move(w);
    stored_ = true;
  }

 private:
  Index3 cells_{0, 0, 0};
  bool stored_ = false;
  std::array<grid::BasicField<float>, 3> w_;
};
FaceWeights compute_face_weights(const SolidGeometry& solids, const Decomposition& dec);

/// Fraction of a unit square inside (phi <= 0: the surface counts as solid),
/// from the signed distance at its corners (counter-clockwise), by linear
/// interpolation along the edges.
double fraction_inside(double bl, double br, double tr, double tl);

}  // namespace ghostflip::solids
