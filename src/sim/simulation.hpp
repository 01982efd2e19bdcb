#pragma once
// The FLIP solver of one rank: a time step as a short list of named, timed
// stages (paper section 3, steps 1-7; the sheet and ghost-mass stages only where the scene names them).

#include <memory>
#include <string>

#include "decomposition/decomposition.hpp"
#include "src/grid/mac.hpp"
#include "src/pressure/pressure.hpp"
#include "src/scene/scene.hpp"
#include "src/sheets/ghost_mass.hpp"
#include "src/sheets/sheets.hpp"
#include "src/solids/solids.hpp"
#include "src/surface/surface.hpp"
#include "src/transfer/transfer.hpp"

namespace ghostflip {

/// Global figures of the current state (one stats.csv row). Collective to compute.
struct StepStats {
  long long particles = 0;
  double total_mass = 0, kinetic_energy = 0, max_speed = 0;
  Vec3 com;
};

/// The halo width a scene needs: trilinear interpolation after one CFL step of
/// advection (cfl + 2 cells) and the reach of the P2G kernel.
int required_halo(const Scene& scene);

class Simulation {
 public:
  /// Collective. Seeds the fluid regions (particles_per_cell^3 per cell,
  /// jittered reproducibly: the jitter and the id of a particle depend on its
  /// cell and slot only, not on the decomposition).
  Simulation(const Scene& scene, const Decomposition& dec);

  /// Largest substep allowed by the CFL number and max_dt. Collective.
  double stable_dt() const;
  /// Advances by dt (one substep). Collective. Throws SolverDiverged.
  /// output_follows: a frame is written after this substep (stages compute
  /// the per-particle output they may otherwise skip, like sigma_ratio).
  void step(double dt, bool output_follows = true);
  /// Global figures. Collective.
  StepStats stats() const;

  const Particles& particles() const { return particles_; }
  Particles& particles() { return particles_; }
  const Scene& scene() const { return scene_; }
  const Decomposition& decomposition() const { return dec_; }
  const SolidGeometry& solids() const { return solids_; }
  const ProjectionStats& last_projection() const { return last_projection_; }
  /// Grid state of the last step (for output and tests).
  const MacField& velocity() const { return u_; }
  MacField& velocity() { return u_; }
  const Field& liquid_phi() const { return phi_; }
  const Field& pressure_q() const { return q_; }
  const FaceWeights& face_weights() const { return weights_; }
  PressureSolver& pressure_solver() { return pressure_; }
  /// Pressure in Pa of the last step (q * rho / dt) and the divergence after it.
  void pressure_field(Field& p) const;
  void divergence_field(Field& div) const;
  double time() const { return time_; }
  /// Extra stats.csv columns of the stages that run (names, then values since
  /// the last call to take_stage_stats). Collective for the values.
  std::vector<std::string> stage_stat_names() const;
  std::vector<double> take_stage_stats();
  long long steps() const { return steps_; }
  /// The stages a substep runs, in order, with their parameters (one line).
  std::string pipeline() const;
  /// The surface stage (effect "surface"), or null.
  const SurfaceStage* surface() const { return surface_.get(); }
  /// Level set and mesh of the current particles (once per written frame).
  /// Collective; does nothing without the surface stage.
  void reconstruct_surface();
  /// The mass P2G uses (Eq. 10): m_G with the ghost-mass stage, else the stored mass.
  const std::vector<double>& p2g_mass() const;

 private:
  void seed();
  /// Halo particles, then the liquid cells and the interface distance. Collective.
  void update_liquid();
  void sort_by_cell();
  void advect(double dt);
  /// Moving solids: face weights and solid face velocities at time_.
  void update_moving_solids();

  const Scene& scene_;
  const Decomposition& dec_;
  SolidGeometry solids_;
  FaceWeights weights_;
  Particles particles_;
  MacField u_, u_old_, u_solid_;  // u_solid_: moving solids only
  Field phi_, q_;
  PressureSolver pressure_;
  P2GKernel kernel_;
  ProjectionStats last_projection_;
  double time_ = 0, last_dt_ = 0;
  long long steps_ = 0;
  int extrapolation_layers_ = 3;
  std::unique_ptr<SheetStage> sheets_;
  std::unique_ptr<GhostMass> ghost_;
  std::unique_ptr<SurfaceStage> surface_;
  long long frame_inserted_ = 0, frame_removed_ = 0;
  bool frame_budget_ = false;
};

}  // namespace ghostflip
