#pragma once
// Solid geometry by signed distance: the container (the domain box) and the
// scene's static boxes and spheres, the fractional face weights of the
// variational boundary (Batty, Bertails & Bridson 2007), and projection of
// particles out of solids.
#include <array>

#include "decomposition/decomposition.hpp"
#include "src/scene/scene.hpp"

namespace ghostflip {

class SolidGeometry {
 public:
  explicit SolidGeometry(const Scene& scene);
  /// Signed distance to the solids alone, positive in free space, negative inside a solid.
  double solid_distance(const Vec3& x) const;
  /// Signed distance to everything a particle must avoid (solids and the domain walls).
  double distance(const Vec3& x) const;
  /// Moves x out of every solid and into the domain, at least `margin` from
  /// walls and solids, along the distance gradient. Returns false when it could
  /// not (the caller then keeps the last valid position).
  bool project_out(Vec3& x, double margin) const;
  bool has_solids() const { return !boxes_.empty() || !spheres_.empty(); }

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

 private:
  Vec3 gradient(const Vec3& x) const;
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
  static Vec3 centre(const SolidSphere& s, double t) { return s.center + t * s.velocity; }
  Vec3 size_;
  double dx_;
  std::vector<SolidBox> boxes_;
  std::vector<SolidSphere> spheres_;
  bool moving_ = false;
  double t_ = 0;
  std::vector<Motion> now_;  ///< each box's motion at t_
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
  void store(std::array<BasicField<float>, 3> w) {
    w_ = std::move(w);
    stored_ = true;
  }

 private:
  Index3 cells_{0, 0, 0};
  bool stored_ = false;
  std::array<BasicField<float>, 3> w_;
};
FaceWeights compute_face_weights(const SolidGeometry& solids, const Decomposition& dec);

/// Fraction of a unit square inside (phi <= 0: the surface counts as solid),
/// from the signed distance at its corners (counter-clockwise), by linear
/// interpolation along the edges.
double fraction_inside(double bl, double br, double tr, double tl);

}  // namespace ghostflip
