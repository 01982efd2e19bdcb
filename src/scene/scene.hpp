#pragma once
// A scene: everything a run needs, read from a TOML file plus command-line
// key=value overrides, checked completely before anything is computed.
#include <stdexcept>
#include <string>
#include <vector>

#include "decomposition/decomposition.hpp"
#include "src/core/vec3.hpp"

namespace ghostflip {

/// Bad input - a scene file, an override or a ghostflip option: names the
/// file (or option), the key and what is expected. The run exits with status 2.
class SceneError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct FluidBlock {
  Vec3 lo, hi, velocity;
};
struct FluidSphere {
  Vec3 center;
  double radius = 0;
  Vec3 velocity;
};
/// A solid box, axis-aligned at t = 0; with the effect moving_solids it
/// translates with `velocity` and rotates with `angular_velocity` (rad/s,
/// right-handed about its direction) about `pivot` (default: the centre).
struct SolidKeyframe {
  double time = 0;
  Vec3 offset;         ///< translation from the t = 0 placement (m)
  double angle = 0;    ///< rotation about `axis` through the box's pivot (radians)
  Vec3 axis{0, 1, 0};  ///< unit vector; default the box's `axis`
};
struct SolidBox {
  Vec3 lo, hi;
  Vec3 velocity, angular_velocity, pivot;
  /// Instead of velocity/angular_velocity: a keyframed path (held before the
  /// first and after the last keyframe): the offset linear between keyframes;
  /// the orientation, R(axis, angle) of each keyframe, linear in the angle
  /// where two keyframes share an axis (several turns possible), else the
  /// shortest rotation between them at constant rate (slerp).
  std::vector<SolidKeyframe> keyframes;
  Vec3 axis{0, 1, 0};
};
/// A solid sphere; with moving_solids it translates with `velocity`.
struct SolidSphere {
  Vec3 center;
  double radius = 0;
  Vec3 velocity;
};

/// Parameters of the thin-sheet stage (paper Table 1; lengths in units of d0).
struct SheetParams {
  double alpha1 = 4.0;          ///< W_smooth radius of covariance and density (Eq. 1-3, 11)
  double alpha2 = 0.2;          ///< thin when sigma3 <= alpha2 * sigma1
  double alpha3 = 0.8;          ///< minimum pair distance, empty radius around a candidate (Eq. 5, 6)
  double alpha4 = 3.5;          ///< maximum pair distance (Eq. 5)
  double alpha6 = 0.2;          ///< removal density threshold, times rho0 (Eq. 13)
  double alpha7 = 0.2;          ///< removal distance (Eq. 14)
  bool removal_both = false;    ///< remove only when Eq. 13 and Eq. 14 hold (default: either)
  long long max_particles = 0;  ///< particle budget, 0 = none
};

/// Surface reconstruction (effect "surface", paper section 4 step 7): a
/// particle level set after Zhu & Bridson (2005) on a grid `factor` times finer
/// than the FLIP grid, and its isosurface.
struct SurfaceParams {
  int factor = 2;              ///< surface cells per FLIP cell and axis (the paper: 256^3 over 128^3)
  double kernel_radius = 2.0;  ///< R of the averaging kernel, units of d0
  double radius = 0;  ///< particle radius r, units of d0; 0: calibrated so a flat block's surface lies on its face
  bool anisotropic = false;  ///< kernels shaped by the sheet stage's covariance (Yu & Turk style; needs thin_sheets;
                             ///< default: whether thin_sheets runs)
  double max_stretch = 4.0;  ///< k_r: largest ratio of covariance eigenvalues the kernel follows
  bool write_level_set = false;  ///< the surface-grid level set into the HDF5 frames
};

/// P2G kernel: trilinear hat, or the paper's W_sharp (Eq. 12).
enum class Kernel { Trilinear, Sharp };

struct Scene {
  std::string file;  ///< where it was read from
  std::string name;
  std::string profile;   ///< the [profiles.<name>] applied, empty for none
  std::string resolved;  ///< the scene after overrides, as TOML (stored in outputs)
  GridGeometry grid;
  Vec3 gravity{0, -9.81, 0};
  double density = 1000;
  double end_time = 1, fps = 30, cfl = 1, max_dt = 0.006;
  double flip_ratio = 0.95;
  Kernel kernel = Kernel::Trilinear;
  double sharp_radius = 1.0;   ///< alpha5: W_sharp radius in units of d0
  double sharp_clamp = 0.1;    ///< W_sharp singularity clamp: |r| >= sharp_clamp * h
  int particles_per_axis = 2;  ///< seeding per cell and axis (2 -> 8 per cell)
  double jitter = 0.1;         ///< seed jitter, fraction of the particle spacing d0
  long long seed = 1;
  double particle_radius = 1.0;  ///< r of the free-surface distance, in units of d0
  std::vector<FluidBlock> fluid_blocks;
  std::vector<FluidSphere> fluid_spheres;
  std::vector<SolidBox> solid_boxes;
  std::vector<SolidSphere> solid_spheres;
  std::string output_folder;
  bool write_frames = true;  ///< HDF5 + XDMF per frame
  bool grid_pressure = false, grid_divergence = false, grid_liquid = false;
  long long max_steps = 0;           ///< stop after this many substeps (0: no limit)
  std::vector<std::string> effects;  ///< stages the scene asks for
  bool thin_sheets = false;          ///< effect "thin_sheets" (paper section 3.1)
  bool ghost_mass = false;           ///< effect "ghost_mass" (paper section 3.2): mass mode ghost, else split
  bool moving_solids = false;        ///< effect "moving_solids": solids move as their velocity keys say
  bool surface = false;              ///< effect "surface": level set and mesh per frame
  SheetParams sheets;
  SurfaceParams surface_params;

  /// Initial particle spacing d0 = dx / particles_per_axis.
  double d0() const { return grid.dx / particles_per_axis; }
};

/// Reads and checks a scene. overrides are "dotted.key=value" strings whose
/// value is TOML ("time.end=0.5", "domain.cells=[32,32,32]", "name=\"x\"";
/// a bare word is taken as a string). Throws SceneError. Not collective: every
/// rank reads the file itself.
Scene load_scene(const std::string& file, const std::vector<std::string>& overrides);

/// Help text listing every scene key with its meaning and default.
std::string scene_keys_help();

}  // namespace ghostflip
