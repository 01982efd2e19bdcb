#pragma once
// The ParaView state every run with frames writes (<folder>/<name>.pvsm):
// `paraview --state` on it opens the particles coloured by their speed, the
// liquid's surface and the grid fields with the time series, framed on the
// domain, the view scripts/view shows and renders. The state is written
// when the run starts, so it names the series files, never their frames:
// ParaView reads the frames the series list when it loads the state, and a
// run still going shows what it has written so far.
#include <string>

#include "src/core/vec3.hpp"
#include "src/scene/scene.hpp"

namespace ghostflip::io {

/// What the view shows. Paths are absolute: ParaView's XDMF reader needs
/// them, and a state opened from another folder still finds its files.
struct ViewSources {
  std::string particles;   ///< <name>.xmf, the particles' Polyvertex series
  std::string grid;        ///< <name>_grid.xmf, empty when output.grid names no field
  std::string grid_field;  ///< the field the grid's slice shows (pressure, divergence or liquid)
  std::string surface;     ///< surface.pvd, empty without the surface stage
  core::Vec3 lo, hi;       ///< the domain box, which the camera frames
  double time = 0;         ///< the time the view opens at (the run's end: its last frame)
  /// The top of the speed colour map when the state opens (m/s); it grows
  /// past that as frames with faster water are shown.
  double speed_top = 1;
  double grid_top = 1;  ///< the same for grid_field (pressure: rho |g| H, the full domain's at its floor)
};

/// A run's view: its files in scene.output.folder (made absolute), with a
/// surface series when `surface` (a stage declares the mesh series
/// "surface"), the grid series when output.grid names a field, opening at
/// time.end; speed_top the speed of water falling the domain's height H
/// (along gravity) from its fastest start, sqrt(v0^2 + 2 |g| H), a scale
/// the run's speeds mostly stay under.
ViewSources view_sources(const scene::Scene& scene, bool surface);

/// The state's file name in the output folder: <name>.pvsm.
std::string view_state_name(const std::string& scene_name);

/// ParaView 5.11 server-manager state XML of the view: the readers, a
/// Calculator `speed` = mag(velocity) colouring the particles (points,
/// Jet, its range growing as the animation plays, with a colour legend),
/// the surface as a translucent shell, the grid's middle slice coloured by
/// grid_field (hidden: one click shows it), the domain's outline, a camera
/// looking at the domain from above one corner, and the time keeper and
/// animation scene stepping through the series' times. Properties the state
/// leaves out keep ParaView's defaults. Pure (no files, no MPI).
std::string view_state(const ViewSources& s);

}  // namespace ghostflip::io
