#pragma once
// A scene: everything a run needs, read from a TOML file plus command-line
// key=value overrides, checked completely before anything is computed. The
// loader reads the core tables ([domain], [time], [physics], [flip],
// [fluid], [solid], [output]) and dispatches each effect's table to the
// effect's own parser; an effect the scene does not name may not have its
// table in the scene.
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "src/config/config.hpp"
#include "src/flip/params.hpp"
#include "src/solids/solids.hpp"
#include "src/stage/stage.hpp"

namespace ghostflip::scene {

using core::Vec3;

/// Frames a run may write: frame files are numbered with 5 digits.
inline constexpr long long kMaxFrames = 99999;

struct TimeParams {
  double end = 1;   ///< simulated end time (s)
  double fps = 30;  ///< frames per second written
  double cfl = 1;   ///< CFL number: cells per RK2 step of a particle's path, and of the substep
  /// time.substep_cfl: cells the fastest particle may move in a substep, cfl
  /// to 2 cfl. Larger than cfl, a particle faster than cfl cells per substep
  /// sub-cycles on its own. 0 (unset) stands for cfl, whatever cfl is set
  /// to, so parameters built in code with only cfl raised keep the two
  /// equal; read it through substep_bound().
  double substep_cfl = 0;
  double max_dt = 0.006;    ///< largest substep (s), the paper's time step
  long long max_steps = 0;  ///< stop after this many substeps (0: no limit)
  bool leapfrog = true;     ///< time.scheme: "leapfrog" (second order) or "symplectic_euler"

  /// The fastest particle's cells per substep: substep_cfl, or cfl if unset.
  double substep_bound() const { return substep_cfl > 0 ? substep_cfl : cfl; }
};

struct FluidBlock {
  Vec3 lo, hi, velocity;
};
struct FluidSphere {
  Vec3 center;
  double radius = 0;
  Vec3 velocity;
};
/// The liquid at t = 0 ([[fluid.block]], [[fluid.sphere]]).
struct FluidParams {
  std::vector<FluidBlock> blocks;
  std::vector<FluidSphere> spheres;
};

struct OutputParams {
  std::string folder;  ///< default out/<name>
  bool frames = true;  ///< HDF5 + XDMF per frame
  bool vdb = false;    ///< also frame_NNNNN.vdb per frame (OpenVDB points and level set; io/vdb_writer.hpp)
  bool pressure = false, divergence = false, liquid = false;  ///< grid fields per frame (output.grid)
  long long checkpoint_every = 0;                             ///< frames between checkpoints (0: none but on a signal)
  long long checkpoint_keep = 2;                              ///< newest checkpoints kept; older ones are removed
};

/// What an effect's parser may look at besides its own table.
struct ParseContext {
  const config::Table& root;
  const std::vector<std::string>& effects;  ///< the effects the scene names
  const solids::SolidParams& solids;
  bool has(const std::string& effect) const;
};

/// A stage as the scene loader sees it (sim/registry.cpp lists them): an
/// effect, which runs where the scene's `effects` names it, or a core stage,
/// which always runs; either may have a TOML table of its own.
struct StageSpec {
  std::string name;                ///< the stage's name (an effect's as in effects = [...])
  bool effect = false;             ///< named in `effects` to run (else a core stage)
  std::string summary;             ///< for --help-scene
  std::string table;               ///< its TOML table, empty for none
  std::vector<std::string> needs;  ///< effects it requires
  /// Reads the stage's table (null: absent; a help-mode table lists its
  /// keys). Null parse: the stage has no parameters.
  std::function<std::shared_ptr<const stage::StageParams>(const config::Table* table, const ParseContext& ctx)> parse;
};

struct Scene {
  std::string file;  ///< where it was read from
  std::string name;
  std::string profile;                 ///< the [profiles.<name>] applied, empty for none
  std::string resolved;                ///< the scene after profile and overrides, as TOML (stored in outputs)
  std::string text;                    ///< the file's text as read (a checkpoint stores it)
  std::vector<std::string> overrides;  ///< the command line's key=value, in order
  grid::GridGeometry grid;
  stage::Constants constants;    ///< grid, d0, density, gravity
  bool separating_walls = true;  ///< physics.separating_walls (pressure::SeparatingWalls)
  double separation_head = 0.1;  ///< physics.separation_head, cells (SeparatingWalls::q_hold)
  TimeParams time;
  flip::FlipParams flip;
  solids::SolidParams solids;
  FluidParams fluid;
  OutputParams output;
  std::vector<std::string> effects;  ///< the effects named, in the scene's order

  bool has(const std::string& effect) const;
  /// Whether a stage runs: every core stage, and the effects named.
  bool runs(const StageSpec& spec) const { return !spec.effect || has(spec.name); }
  /// The parameters a stage's parser returned (an effect must be named; the
  /// stage must have a parser).
  template <class P>
  const P& params(const std::string& effect) const {
    return dynamic_cast<const P&>(*stage_params.at(effect));
  }
  std::map<std::string, std::shared_ptr<const stage::StageParams>> stage_params;
};

/// Reads and checks a scene (config::Document: profile, then overrides).
/// Throws core::InputError. Not collective: every rank reads the file itself.
Scene load(const std::string& file, const std::vector<std::string>& overrides, const std::vector<StageSpec>& stages);
/// The same from a scene's text (as a checkpoint stores it); `file` names it
/// in messages.
Scene load_text(const std::string& file, const std::string& text, const std::vector<std::string>& overrides,
                const std::vector<StageSpec>& stages);

/// The profiles every scene has (draft, production, reference: numerical
/// settings chosen by the accuracy study), used where a scene does not
/// define a profile of that name itself: (name, TOML text of its table).
const std::vector<std::pair<std::string, std::string>>& presets();

/// Every scene key with its meaning, default and range (the loader's own
/// reading code run in help mode).
std::string keys_help(const std::vector<StageSpec>& effects);

}  // namespace ghostflip::scene
