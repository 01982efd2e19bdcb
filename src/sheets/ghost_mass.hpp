#pragma once
// Ghost density and ghost mass (paper section 3.2, Eq. 15-19): after the sheet
// stage has inserted particles, the mass that P2G (Eq. 10) and the density
// (Eq. 11) use is redistributed by how densely the particles lie, so that
// particles in sheets stop carrying near-zero mass, while the total stays
// the mass the fluid started with.
#include <cstdint>
#include <vector>

#include "decomposition/decomposition.hpp"
#include "src/scene/scene.hpp"

namespace ghostflip {

/// Global figures of m_G (stats.csv).
struct GhostReport {
  double sum = 0, min = 0, max = 0;
};

/// The stage. Adds the particle attribute ghost_mass (m_G); the stored mass
/// (Particles::mass, m0 and the sheet stage's split bookkeeping) is left alone.
class GhostMass {
 public:
  /// Collective: sigma_target (Eq. 16) is the global sum of the masses now,
  /// the seeded m0, fixed for the run. m_G starts as the mass.
  GhostMass(const Scene& scene, const Decomposition& dec, Particles& p);

  /// Eq. 15-19 for all particles (inserted ones included); returns the
  /// global max of rho_G (Eq. 17). Collective: one halo gather, one max and
  /// one sum reduction.
  double run(Particles& p);
  /// Sum, min and max of m_G over all particles. Collective.
  GhostReport report(const Particles& p) const;

  size_t slot() const { return slot_; }
  double sigma_target() const { return sigma_target_; }
  /// rho_G of each owned particle, from the last run (tests).
  const std::vector<double>& ghost_density() const { return rho_; }

 private:
  const Decomposition& dec_;
  double radius_;  ///< alpha5 d0
  double sigma_target_ = 0;
  size_t slot_;
  std::vector<double> rho_;
};

}  // namespace ghostflip
