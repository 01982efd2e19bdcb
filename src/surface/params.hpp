#pragma once
// The surface stage's parameters ([surface]) and the figures the rest of the
// program needs of it without VTK: the stage itself (surface.hpp) lives in
// the VTK module (factory.hpp), which a run loads only when its pipeline has
// the surface effect.
#include <algorithm>
#include <cmath>

#include "src/config/config.hpp"
#include "src/stage/stage.hpp"

namespace ghostflip::surface {

/// Surface reconstruction parameters ([surface]): a particle level set after
/// Zhu & Bridson (2005) on a grid `factor` times finer than the FLIP grid,
/// and its isosurface.
struct SurfaceParams : stage::StageParams {
  int factor = 2;              ///< surface cells per FLIP cell and axis (the paper: 256^3 over 128^3)
  double kernel_radius = 2.0;  ///< R of the averaging kernel, units of d0
  double radius = 0;  ///< particle radius r, units of d0; 0: calibrated so a flat block's surface lies on its face
  bool anisotropic = true;         ///< kernels shaped by each particle's neighbourhood covariance
  double covariance_radius = 4.0;  ///< W_smooth radius of that covariance (Eq. 1-2), units of d0
  double max_stretch = 4.0;        ///< k_r: largest ratio of covariance eigenvalues the kernel follows
  bool write_level_set = false;    ///< the surface-grid level set into the HDF5 frames
  double min_void = 1.0;           ///< closed air pockets smaller than this many d0^3 are removed
};
/// Reads [surface] (null: absent). Throws core::InputError.
SurfaceParams parse_surface(const config::Table* table);

/// Global size of the surface of the last reconstruction.
struct SurfaceMeasures {
  long long triangles = 0;
  double area = 0;  ///< m^2
  /// Enclosed volume in m^3: the divergence theorem over the mesh, closed
  /// on the domain walls by the patches its boundary cuts out of them.
  double volume = 0;
};

/// Ghost cells the stage needs: its halo particles reach the largest
/// (stretched) kernel radius, and the covariance radius.
inline int halo_cells(const SurfaceParams& q, const stage::Constants& c) {
  const double reach =
      q.anisotropic ? std::max(q.kernel_radius * std::sqrt(q.max_stretch), q.covariance_radius) : q.kernel_radius;
  return static_cast<int>(std::ceil(reach * c.d0 / c.grid.dx));
}

}  // namespace ghostflip::surface
