#include "src/solids/solids.hpp"

#include <algorithm>
#include <cmath>

namespace ghostflip {

SolidGeometry::SolidGeometry(const Scene& scene)
    : size_(scene.grid.size()), dx_(scene.grid.dx), boxes_(scene.solid_boxes), spheres_(scene.solid_spheres) {}

double SolidGeometry::solid_distance(const Vec3& x) const {
  double d = 1e30;
  for (const auto& b : boxes_) {
    // Exact box distance: outside part and (negative) inside part.
    Vec3 q;
    double inside = -1e30;
    for (int a = 0; a < 3; ++a) {
      const double c = 0.5 * (b.lo[a] + b.hi[a]), h = 0.5 * (b.hi[a] - b.lo[a]);
      q[a] = std::abs(x[a] - c) - h;
      inside = std::max(inside, q[a]);
    }
    const Vec3 out{std::max(q.x, 0.0), std::max(q.y, 0.0), std::max(q.z, 0.0)};
    d = std::min(d, norm(out) + std::min(inside, 0.0));
  }
  for (const auto& s : spheres_) d = std::min(d, norm(x - s.center) - s.radius);
  return d;
}

double SolidGeometry::distance(const Vec3& x) const {
  double d = solid_distance(x);
  for (int a = 0; a < 3; ++a) d = std::min({d, x[a], size_[a] - x[a]});
  return d;
}

Vec3 SolidGeometry::gradient(const Vec3& x) const {
  const double h = 1e-3 * dx_;
  Vec3 g;
  for (int a = 0; a < 3; ++a) {
    Vec3 p = x, m = x;
    p[a] += h;
    m[a] -= h;
    g[a] = (distance(p) - distance(m)) / (2 * h);
  }
  return g;
}

bool SolidGeometry::project_out(Vec3& x, double margin) const {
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
    case 4: return 1;
    case 0: return 0;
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
  std::array<BasicField<float>, 3> w;
  const double dx = dec.geometry().dx;
  const Index3& n = dec.geometry().cells;
  for (int a = 0; a < 3; ++a) {
    const Stagger s = face_stagger(a);
    w[a] = dec.make_field<float>(s, 1.0f);
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    for_each(w[a].ghosted(), [&](int i, int j, int k) {
      const Index3 idx{i, j, k};
      if (idx[a] == 0 || idx[a] == n[a]) {  // container walls
        w[a](i, j, k) = 0.0f;
        return;
      }
      // Corners of the face, counter-clockwise in the (b, c) plane.
      auto corner = [&](int db, int dc) {
        Vec3 x{idx[0] * dx, idx[1] * dx, idx[2] * dx};
        x[b] += db * dx;
        x[c] += dc * dx;
        return solids.solid_distance(x);
      };
      const double solid = fraction_inside(corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1));
      w[a](i, j, k) = static_cast<float>(std::clamp(1.0 - solid, 0.0, 1.0));
    });
  }
  result.store(std::move(w));
  return result;
}

}  // namespace ghostflip
