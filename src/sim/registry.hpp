#pragma once
// The one list of stages: the FLIP core and every effect a scene can name,
// in the order a step runs them (paper section 3, steps 1-7). The scene
// loader learns the effects (names, tables, dependencies) from it, the
// Simulation builds its pipeline from it, and the halo width is the largest
// any built stage needs.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "src/scene/scene.hpp"
#include "src/stage/stage.hpp"
#include "src/transfer/kernels.hpp"

namespace ghostflip::sim {

/// One stage of the registry.
struct Entry {
  /// Its name, whether it is an effect (runs only where the scene names it)
  /// or a core stage (always runs), its table and parser.
  scene::StageSpec spec;
  /// Ghost layers (cells) of the grid fields the stage needs; 0: none.
  std::function<int(const scene::Scene&)> halo;
  /// Builds the stage for a scene. Collective.
  std::function<std::unique_ptr<stage::Stage>(const scene::Scene&, stage::FluidState&)> make;
};

class Registry {
 public:
  /// The stages of ghostflip.
  static const Registry& standard();
  /// This registry with `e` inserted right after the stage named `after`
  /// (for a stage of one's own, as in docs/architecture.md's example).
  Registry with(Entry e, const std::string& after) const;

  const std::vector<Entry>& entries() const { return entries_; }
  /// Every stage's spec, for the scene loader.
  std::vector<scene::StageSpec> specs() const;
  /// The entries a scene runs, in order.
  std::vector<const Entry*> pipeline(const scene::Scene& s) const;
  /// The halo width of a scene: the largest the stages it runs need (at
  /// least 3: trilinear interpolation after a CFL-1 step needs 3).
  int halo(const scene::Scene& s) const;

 private:
  std::vector<Entry> entries_;
};

/// The P2G kernel of a scene's [flip] table.
transfer::P2GKernel p2g_kernel(const scene::Scene& s);
/// Faces of the projection's extrapolation into the air: a particle moves
/// at most cfl cells in a substep and interpolation reaches one more; the
/// halo bounds it (P2G's own: flip::ToGridStage::p2g_layers).
int extrapolation_layers(const scene::Scene& s, const stage::FluidState& st);

/// Reads a scene with the standard registry's effects.
scene::Scene load_scene(const std::string& file, const std::vector<std::string>& overrides,
                        const Registry& registry = Registry::standard());

}  // namespace ghostflip::sim
