#pragma once
// Ghost density and ghost mass (paper section 3.2, Eq. 15-19): after the sheet
// stage has inserted particles, the mass that P2G (Eq. 10) and the density
// (Eq. 11) use is redistributed by how densely the particles lie, so that
// particles in sheets stop carrying near-zero mass, while the total stays
// the mass the fluid started with.
#include <cmath>
#include <cstdint>
#include <vector>

#include "src/core/log.hpp"
#include "src/stage/stage.hpp"

namespace ghostflip::ghost_mass {

using decomposition::Decomposition;
using particles::Particles;

/// [ghost_mass]: its parameters.
struct GhostMassParams : stage::StageParams {
  /// Eq. 11's ghost density reaches the pressure: the projection divides by
  /// rho_G / rho per face (stage::FluidState::face_density).
  bool pressure = false;
};
GhostMassParams parse_ghost_mass(const config::Table* table);

/// Global figures of m_G (stats.csv).
struct GhostReport {
  double sum = 0, min = 0, max = 0;
};

/// The stage (effect ghost_mass; the scene loader requires thin_sheets).
/// Adds the particle attribute ghost_mass (m_G) and makes it the transfer
/// mass of P2G and of the sheet stage's density; the stored mass
/// (Particles::mass, m0 and the sheet stage's split bookkeeping) is left
/// alone (the registry makes it the transfer mass as it builds the stage,
/// before any stage connects). Columns ghost_mass_sum, ghost_mass_min, ghost_mass_max. Event gfGhostMass.
class GhostMass : public stage::Stage {
 public:
  /// Collective: sigma_target (Eq. 16) is the global sum of the masses now,
  /// the seeded m0, fixed for the run. m_G starts as the mass. radius:
  /// alpha5 d0 (m).
  GhostMass(double radius, const Decomposition& dec, Particles& p);
  /// Ghost cells it needs: its halo particles reach the radius (alpha5 d0).
  static int halo_cells(double radius, double dx) { return static_cast<int>(std::ceil(radius / dx)); }

  std::string name() const override { return "ghost_mass"; }
  std::string describe() const override;
  void run(stage::FluidState& s) override { pass(s.particles, s.shared_grid.get(), s.shared_grid_reach); }
  std::vector<stage::Column> columns() const override;
  std::vector<double> values(const stage::FluidState& s) override;
  /// Eq. 16's target is the seeded mass: a restart's particles sum to it
  /// only up to round-off (insertion splits masses), so it is carried.
  void carry(stage::Carry& c, stage::FluidState&) override { c.number("sigma_target", sigma_target_); }

  /// Eq. 15-19 for all particles (inserted ones included); returns the
  /// global max of rho_G (Eq. 17). Collective: one halo gather, one max and
  /// one sum reduction. grid (optional): a neighbour grid over p (owned
  /// particles first, in their order) and halo copies within `reach` (m) of
  /// the owned region, whose buckets are at least two radii wide: it stands
  /// in for the halo gather and the grid of radius alpha5 d0 when it reaches
  /// that far (else the pass builds its own). Points beyond the radius add
  /// nothing and the sums are integers, so either way gives the same bits.
  double pass(Particles& p, const particles::NeighbourGrid* grid = nullptr, double reach = 0);
  /// Sum, min and max of m_G over all particles. Collective.
  GhostReport report(const Particles& p) const;

  particles::Attribute attribute() const { return attribute_; }
  double sigma_target() const { return sigma_target_; }
  /// rho_G of each owned particle, from the last pass (tests).
  const std::vector<double>& ghost_density() const { return rho_; }

 private:
  const Decomposition& dec_;
  double radius_;  ///< alpha5 d0
  double sigma_target_ = 0;
  particles::Attribute attribute_;
  std::vector<double> rho_;
  core::Event event_{"gfGhostMass"};
};

}  // namespace ghostflip::ghost_mass
