#pragma once
// The FLIP solver of one rank: the seeded fluid state and the pipeline of
// stages a scene runs (sim/registry.cpp), a substep at a time.
#include <memory>
#include <string>
#include <vector>

#include "decomposition/balance.hpp"
#include "src/scene/scene.hpp"
#include "src/sim/registry.hpp"
#include "src/stage/stage.hpp"

namespace ghostflip::sim {

using decomposition::Decomposition;

/// Global figures of the current state (one stats.csv row). Collective to compute.
struct StepStats {
  long long particles = 0;
  double total_mass = 0, kinetic_energy = 0, max_speed = 0;
  core::Vec3 com;
};

class Simulation {
 public:
  /// Seed: particles from the scene's fluid regions. Restore: none; a
  /// checkpoint fills them (io/checkpoint.hpp), then restored().
  enum class Start { Seed, Restore };
  /// Collective. Seeds the fluid regions (particles_per_cell^3 per cell,
  /// jittered reproducibly: the jitter and the id of a particle depend on its
  /// cell and slot only, not on the decomposition), builds the scene's
  /// stages and computes the liquid cells of frame 0. dec's halo must be
  /// registry.halo(scene).
  Simulation(const scene::Scene& scene, const Decomposition& dec, const Registry& registry = Registry::standard(),
             Start start = Start::Seed);

  /// Largest substep allowed by the CFL number, max_dt and the stages. Collective.
  double stable_dt() const;
  /// Advances by dt: every substep stage in order. output_follows: a frame
  /// is written after this substep (stages then compute the per-particle
  /// output they may otherwise skip, like sigma_ratio). Collective; throws
  /// core::SolverDiverged.
  void step(double dt, bool output_follows = true);
  /// The per-frame stages (the surface), before a frame is written. Collective.
  void frame();
  /// Global figures. Collective.
  StepStats stats() const;
  /// The imbalance of the particles and of the liquid cells over the ranks.
  /// Collective.
  decomposition::Imbalance imbalance() const;
  /// Names in c what a restart needs besides the particles: the time, the
  /// substeps, the last pressure (the next solve's initial guess) and every
  /// stage's Stage::carry, each stage's under its name. Not collective.
  void carry(stage::Carry& c);
  /// After a checkpoint restored the particles and carry(): the solids at
  /// the restored time and the liquid cells, as the constructor computes
  /// them at t = 0. Collective.
  void restored();
  /// The state of `from` moved onto another split of the same grid on the
  /// same processes (load balancing): the particles go to their new owners,
  /// the carry (time, last pressure, the stages' numbers and fields) is
  /// remapped, the stages are built anew. `from` is destroyed on the way,
  /// before the new grids are allocated, so the job never holds both; its
  /// decomposition must outlive the call. Collective.
  static std::unique_ptr<Simulation> moved(std::unique_ptr<Simulation> from, const Decomposition& to,
                                           const Registry& registry = Registry::standard());

  const stage::FluidState& state() const { return state_; }
  stage::FluidState& state() { return state_; }
  const particles::Particles& particles() const { return state_.particles; }
  const scene::Scene& scene() const { return scene_; }
  /// The stages in pipeline order (substep stages, then per-frame ones).
  const std::vector<std::unique_ptr<stage::Stage>>& stages() const { return stages_; }
  /// The stage of type S, or null when the scene does not run it.
  template <class S>
  S* find() const {
    for (const auto& st : stages_)
      if (auto* s = dynamic_cast<S*>(st.get())) return s;
    return nullptr;
  }
  /// The stages with their parameters (one line, printed and stored in every file).
  std::string pipeline() const;
  double time() const { return state_.time; }
  long long steps() const { return state_.steps; }

 private:
  void seed();
  const scene::Scene& scene_;
  stage::FluidState state_;
  std::vector<std::unique_ptr<stage::Stage>> stages_;
};

}  // namespace ghostflip::sim
