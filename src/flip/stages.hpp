#pragma once
// The FLIP core's stages, in the order a substep runs them (paper section 3,
// step 6 and the transfer around it): the liquid region, P2G, gravity, (the
// projection: pressure/projection.hpp), G2P, advection, migration; and the
// effect moving_solids, which places the solids at the start of a substep.
#include <algorithm>
#include <cmath>
#include <string>

#include "src/core/log.hpp"
#include "src/flip/params.hpp"
#include "src/stage/stage.hpp"

namespace ghostflip::flip {

using stage::FluidState;

/// gfHaloParticles, gfLiquid: copies of the neighbours' particles within one
/// cell, then the liquid cells and the air cells' interface distance
/// d = min (|x - x_air| - r) (liquid.hpp). Writes the grid field liquid when
/// asked (output.grid).
class LiquidStage : public stage::Stage {
 public:
  /// radii: of the free-surface distance (m); write_liquid: the 0/1 liquid
  /// cells go into the frames.
  LiquidStage(const DistanceRadii& radii, bool write_liquid);
  std::string name() const override { return "liquid"; }
  std::string describe() const override { return "halo particles, liquid distance"; }
  void run(FluidState& s) override;
  std::vector<stage::GridOutput> grid_outputs(const FluidState& s) const override;

 private:
  DistanceRadii radii_;
  bool write_liquid_;
  /// Solid-centred cells across an open face from liquid are liquid.
  static void extend_into_solids(FluidState& s);
  core::Event halo_{"gfHaloParticles"}, liquid_{"gfLiquid"};
};

/// gfP2G, gfExtrapolate: P2G (Eq. 10) with the transfer mass (m_G with the
/// ghost-mass stage), values extended `layers` faces into the air, then kept
/// as u_old, FLIP's reference.
class ToGridStage : public stage::Stage {
 public:
  ToGridStage(const transfer::P2GKernel& kernel, double alpha5, int layers);
  /// The faces of extrapolation P2G needs, of the `layers` the projection's
  /// needs. Until the projection the grid is read only on the faces of
  /// liquid cells (the divergence) and of the particles' trilinear stencils
  /// (G2P's u_old), and the projection replaces every face not beside a
  /// liquid cell with its own extrapolation. With the trilinear kernel a
  /// particle deposits on every face of its stencil, and so on both faces
  /// of its cell along the face's axis; a liquid cell without particles (an
  /// air pocket closed, a solid-centred cell) lies across a face from one
  /// with particles (or from such a cell), so two faces reach all of them:
  /// the run is the same bit for bit as with all `layers`, at under half
  /// the extrapolation (5 faces at cfl 3). W_sharp reaches less than a
  /// cell (alpha5 d0) and keeps them all.
  static int p2g_layers(const transfer::P2GKernel& kernel, int layers) {
    return kernel.kind == transfer::Kernel::Trilinear ? std::min(layers, 2) : layers;
  }
  /// Ghost cells it needs: W_sharp reaches h from a particle, plus its cell (none for trilinear).
  static int halo_cells(const transfer::P2GKernel& k, double dx) {
    return k.kind == transfer::Kernel::Sharp ? static_cast<int>(std::ceil(k.h / dx)) + 1 : 0;
  }
  std::string name() const override { return "p2g"; }
  std::string describe() const override;
  void connect(FluidState& s) override { ghost_ = static_cast<bool>(s.transfer_mass); }
  void run(FluidState& s) override;

 private:
  /// s.face_density from the summed weights of this P2G (in u_old).
  void face_density(FluidState& s) const;
  transfer::P2GKernel kernel_;
  double alpha5_;
  int layers_;
  bool ghost_ = false;
  core::Event p2g_{"gfP2G"}, extrapolate_{"gfExtrapolate"};
};

/// gfForces: gravity, u += g dt on every face.
class ForcesStage : public stage::Stage {
 public:
  std::string name() const override { return "forces"; }
  std::string describe() const override { return "gravity"; }
  void run(FluidState& s) override;

 private:
  core::Event forces_{"gfForces"};
};

/// gfG2P: v = flip (v + u - u_old) + (1 - flip) u, trilinear.
class ToParticlesStage : public stage::Stage {
 public:
  /// G2P blends FLIP and PIC by flip_ratio per ratio_time of simulated time:
  /// a substep dt uses flip_ratio^(dt / ratio_time). Applied per substep
  /// with a fixed ratio, the PIC share's damping grew with the number of
  /// substeps: halving the CFL made the liquid more viscous. With the
  /// power, n substeps of dt damp as one of n dt (1 - flip of FLIP's
  /// memory is lost per ratio_time whatever the step). Pure PIC (0) stays a
  /// per-transfer average.
  ToParticlesStage(double flip_ratio, double ratio_time) : flip_(flip_ratio), ratio_time_(ratio_time) {}
  /// The FLIP share of a substep of dt.
  double substep_ratio(double dt) const { return flip_ >= 1 ? 1.0 : std::pow(flip_, dt / ratio_time_); }
  std::string name() const override { return "g2p"; }
  std::string describe() const override;
  /// Does nothing where the advection that follows does the blend
  /// (AdvectionStage::fuse).
  void run(FluidState& s) override;
  bool fused() const { return fused_; }

 private:
  friend class AdvectionStage;
  double flip_, ratio_time_;
  bool fused_ = false;
  core::Event g2p_{"gfG2P"};
};

/// gfAdvect: RK2 (midpoint) through the grid velocity; a particle that ends
/// in a solid or outside the domain is pushed out (from a moving solid back
/// along its path in the solid's frame), else kept where it was.
///
/// The substep's CFL bound comes from the particles' speeds before the step
/// (Simulation::stable_dt); the projected grid velocity it advects through
/// can be faster (at an impact). With substep_cfl = cfl (the default) the
/// stage bounds the grid's speed (the largest |u_a| of each axis, which
/// bounds every trilinear sample) and splits every particle's advection
/// into as many RK2 sub-steps as keep each one within cfl cells. With a
/// larger substep_cfl (the fastest particle may move up to that many cells,
/// so a few fast ones no longer set everyone's substep) each particle
/// sub-cycles on its own: one whose own speed at its start would carry it
/// more than cfl cells takes 2, 4, 8 ... equal RK2 steps, each within cfl
/// cells at that speed, the solids moving with them. A particle that would
/// still leave the rank's ghost cells is an error, never a silently clamped
/// sample.
class AdvectionStage : public stage::Stage {
 public:
  AdvectionStage(double cfl, double substep_cfl) : cfl_(cfl), substep_cfl_(substep_cfl) {}
  /// Ghost cells it needs: a substep moves a particle at most reach(cfl)
  /// cells (cfl, and as much again for a grid faster than the particles:
  /// the 40^3 dam break's grid bound reached 1.7 cfl at cfl 5), and
  /// trilinear interpolation reaches one more face.
  static int halo_cells(double cfl) { return reach_cells(cfl) + 2; }
  static int reach_cells(double cfl) { return static_cast<int>(std::ceil(2 * cfl)); }
  std::string name() const override { return "advection"; }
  std::string describe() const override {
    std::string d = g2p_ ? "RK2 advect (one pass with G2P)" : "RK2 advect";
    if (substep_cfl_ > cfl_) d += ", fast particles sub-cycled on their own";
    return d;
  }
  void run(FluidState& s) override;
  /// Takes over the G2P stage that runs right before it (nothing between
  /// them moves a particle or changes a velocity field): the first RK2
  /// sub-step samples u at the particle's position, where G2P samples u and
  /// u_old, so one pass does both with the same stencils (three of the
  /// advection's six per particle saved), and the particles end bit for
  /// bit where the two stages one after the other leave them. Its time
  /// counts under gfAdvect; gfG2P then does not run.
  void fuse(ToParticlesStage& g2p) {
    g2p.fused_ = true;
    g2p_ = &g2p;
  }
  std::vector<stage::Column> columns() const override;
  std::vector<double> values(const FluidState& s) override;
  void carry(stage::Carry& c, FluidState&) override {
    c.number("frame_cfl", frame_cfl_);
    c.count("frame_subcycles", frame_subcycles_);
    // A checkpoint of an earlier build lacks them: the frame's figures then
    // start from the restart.
    c.optional_number("frame_move", frame_move_);
    c.optional_number("frame_subcycled", frame_subcycled_);
  }

 private:
  /// The largest grid speed bound, in cells per substep, over the substeps
  /// since the last values() (collective: every rank computes it).
  double grid_cfl(const FluidState& s) const;
  /// substep_cfl > cfl: one pass for the particles within cfl cells, then
  /// the faster ones in 2^L equal steps (level L), the solids set to the
  /// end of each (land: an RK2 step's checks and push-out). Returns the
  /// particles that sub-cycled on this rank.
  template <class Land, class Moved>
  long long advect_each(FluidState& s, Land& land, Moved& moved);
  double cfl_, substep_cfl_;
  const ToParticlesStage* g2p_ = nullptr;  ///< fused G2P, or none
  double frame_cfl_ = 0;
  long long frame_subcycles_ = 0;
  double frame_move_ = 0;       ///< the longest move of a particle in a substep since values() (cells)
  double frame_subcycled_ = 0;  ///< particle-substeps sub-cycled on their own since values() (a count)
  core::Event advect_{"gfAdvect"};
};

/// gfMigrate: particles to the rank owning their cell, then a stable
/// counting sort by cell, so that P2G and G2P walk memory in grid order.
class MigrationStage : public stage::Stage {
 public:
  std::string name() const override { return "migration"; }
  std::string describe() const override { return "migrate"; }
  void run(FluidState& s) override;

 private:
  core::Event migrate_{"gfMigrate"};
};

/// gfSolids, effect moving_solids: the solids placed at the substep's start,
/// the face weights from their distance at every grid node, and the solids'
/// velocity on the closed part of every face (u . n = u_solid . n in the
/// projection). Allocates the solid face velocities.
class MovingSolidsStage : public stage::Stage {
 public:
  /// cfl: a solid moves at most min(cfl, max(1, T / 2)) cells per substep
  /// (max_dt), T the thinnest moving solid's thickness in cells, so a
  /// particle it sweeps over ends inside it and is pushed back to the side
  /// it came from (a particle carried through more than T would come out
  /// on the far side). One cell at the least: a solid two cells thick or
  /// thinner keeps the bound of earlier builds.
  MovingSolidsStage(FluidState& s, double cfl);
  std::string name() const override { return "moving_solids"; }
  std::string describe() const override { return "moving solids"; }
  void run(FluidState& s) override;
  double max_dt(const FluidState& s) const override;

 private:
  double cfl_;
  core::Event solids_{"gfSolids"};
};

}  // namespace ghostflip::flip
