#pragma once
// The ghostflip program: arguments, the frame loop and the exit status.
#include <string>
#include <vector>

#include "decomposition/runtime.hpp"

namespace ghostflip::app {

/// The command line split into its parts (before PETSc sees it).
struct Args {
  std::string scene, error;
  std::string restart;                 ///< --restart FILE|FOLDER: the checkpoint to go on from
  std::vector<std::string> overrides;  ///< key=value scene overrides
  std::vector<char*> petsc;            ///< argv[0] + PETSc options, null-terminated
  bool help = false, help_scene = false;
};
Args split_args(int argc, char** argv);

/// Text of --help.
extern const char* const kUsage;
/// Text of --help-scene (every scene key, from the loader's own code).
std::string scene_help();

/// Loads the scene (or a checkpoint's), seeds (or restores), runs every
/// frame and writes the output and the checkpoints; prints the start lines
/// and a progress line per frame on rank 0. Collective. Throws
/// core::InputError (exit 2), core::SolverDiverged and core::Unstable
/// (exit 3), core::Interrupted (exit 4: a signal, after a checkpoint).
void run(const Args& args, const decomposition::Runtime& runtime);

}  // namespace ghostflip::app
