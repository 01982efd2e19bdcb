#pragma once
// Volume correction: FLIP advects particles through a velocity that is
// divergence free on the grid but not between the particles, so they drift
// into clumps and the liquid they represent loses volume (the dam break at
// rest lost 11% of its surface volume and half a cell of depth). After
// Kugelstadt et al. (2019, "Implicit density projection for volume
// conserving liquids"), each substep measures the particles' density on the
// grid and moves the particles, not their velocities, by the gradient of a
// potential that removes the density error: -div grad psi = e over the
// liquid, psi = 0 at the free surface, no flux through solids, and
// x += -grad psi.
#include <string>

#include "src/config/config.hpp"
#include "src/core/log.hpp"
#include "src/pressure/pressure.hpp"
#include "src/stage/stage.hpp"

namespace ghostflip::pressure {

/// [volume]: the correction's parameters.
struct VolumeParams : stage::StageParams {
  bool correction = true;  ///< correct at all
  /// "positions": move the particles by -grad psi (Kugelstadt et al.);
  /// "velocity": add -grad psi / dt to the grid velocity instead (a volume
  /// source in the projection, as FLIP codes often do), for comparison.
  std::string mode = "positions";
  double tolerance = 0.015;  ///< no solve while every cell's smoothed density error is below this (docs/volume.md)
  double max_shift = 0.25;   ///< largest displacement of a particle per correction, in cells
  int every = 2;             ///< substeps between corrections (1, 2 and 4 keep the same volume: docs/volume.md)
};
VolumeParams parse_volume(const config::Table* table);

/// Stage `volume` (core, after the projection): gfVolumeDensity (the
/// density deposit), gfVolumeBuild, gfVolumeSolve (KSP prefix volume_),
/// gfVolumeShift. Columns volume_density_error (the largest smoothed error before the
/// correction in the frame's last substep) and volume_solves (in the frame).
class VolumeStage : public stage::Stage {
 public:
  VolumeStage(const VolumeParams& params, const Decomposition& dec);
  std::string name() const override { return "volume"; }
  std::string describe() const override;
  void run(stage::FluidState& s) override;
  std::vector<stage::Column> columns() const override;
  std::vector<double> values(const stage::FluidState& s) override;
  void carry(stage::Carry& c, stage::FluidState& s) override;

  /// The density of the particles' stored mass on the cell centres,
  /// relative to rho0 (1 in the seeded bulk): trilinear deposits, those
  /// beyond a container wall folded back into the mirror cell (the lattice
  /// goes on into the wall). Halos filled. Collective.
  void density(const stage::FluidState& s, grid::Field& rho) const;
  /// The error the correction removes: rho - 1 in liquid cells whose six
  /// neighbours are liquid or solid (an interior void pulls particles in),
  /// max(rho - 1, 0) in liquid cells next to air (the surface is sparse by
  /// nature), 0 elsewhere (halos too). In place: e holds the density on
  /// entry. Not collective.
  void error(const stage::FluidState& s, grid::Field& e) const;
  /// The largest |e| smoothed by [1 2 1]/4 along each axis over the liquid
  /// cells, which decides whether to correct (the seeding's jitter noise
  /// cancels in it; the correction then removes e itself). Fills e's halo.
  /// Collective.
  double smoothed_max(const stage::FluidState& s, grid::Field& e) const;

 private:
  VolumeParams prm_;
  PressureSolver solver_;
  grid::Field psi_;  ///< the last correction's potential: the next one's initial guess
  double last_max_ = 0;
  long long solves_ = 0;  // since the last values()
  long long substeps_ = 0;
  core::Event density_event_{"gfVolumeDensity"}, shift_event_{"gfVolumeShift"};
};

}  // namespace ghostflip::pressure
