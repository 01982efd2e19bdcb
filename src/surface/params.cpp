#include "src/surface/params.hpp"

namespace ghostflip::surface {

SurfaceParams parse_surface(const config::Table* t) {
  SurfaceParams q;
  if (!t) return q;
  q.factor = static_cast<int>(t->integer("factor", q.factor, 1, 8, "surface cells per FLIP cell and axis"));
  q.kernel_radius =
      t->number("kernel_radius", q.kernel_radius, {0.5, 8, true}, "R of the Zhu-Bridson averaging kernel, units of d0");
  q.radius = t->number("radius", q.radius, {0, q.kernel_radius},
                       "particle radius r, units of d0; 0: calibrated so that a flat block of seeded particles has "
                       "its surface on its face");
  q.anisotropic =
      t->boolean("anisotropic", q.anisotropic, "kernels shaped by each particle's neighbourhood covariance");
  q.covariance_radius = t->number("covariance_radius", q.covariance_radius, {0.5, 10, true},
                                  "W_smooth radius of that covariance (Eq. 1-2), units of d0");
  q.max_stretch =
      t->number("max_stretch", q.max_stretch, {1, 100}, "k_r, the largest eigenvalue ratio a kernel follows");
  q.write_level_set = t->boolean("write_level_set", q.write_level_set, "the surface-grid level set into the frames");
  q.min_void = t->number("min_void", q.min_void, {0, 1e6},
                         "closed air pockets of the mesh smaller than this many particle volumes d0^3 are removed");
  return q;
}

}  // namespace ghostflip::surface
