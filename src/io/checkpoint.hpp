#pragma once
// Checkpoints: what a run needs to go on as if it had not stopped, in one
// HDF5 file (format in docs/output.md): every particle with every
// attribute (hidden ones too), each stage's carried state (Stage::carry:
// warm starts, counters, Eq. 16's target), the time and substeps, the frame
// loop's place, the writers' series, and the scene's text and overrides.
// Written collectively under a temporary name and renamed when complete;
// every dataset carries a checksum, so a damaged file is refused (exit 2)
// rather than continued from. A restart on the rank count that wrote it
// gives each rank its particles in their order, so the run continues bit
// for bit; on another count the particles go to their new owners
// (Decomposition::redistribute) and grid values are read over each rank's
// new box. Nothing is random: the seed jitter is a hash of particle ids.
#include <array>
#include <string>
#include <utility>
#include <vector>

#include "src/sim/simulation.hpp"

namespace ghostflip::io {

/// A checkpoint's description: the run it continues and where its loop was.
struct CheckpointHeader {
  std::string path;  ///< the file (set by read_checkpoint_header)
  std::string scene_file, scene_text;
  std::vector<std::string> overrides;
  std::string pipeline;
  std::string petsc_options;  ///< the PETSc options of the run that wrote it (not applied on a restart)
  int ranks = 0;              ///< ranks that wrote it
  /// Their split: cells per slab along each axis (empty in a checkpoint
  /// written before load balancing). A restart on as many ranks goes on
  /// with it, so that it continues bit for bit.
  std::array<std::vector<int>, 3> split;
  int frame = 0;                 ///< the last frame written before it
  long long frame_substeps = 0;  ///< substeps since that frame (a signal stops mid-frame)
  double time = 0;
  long long steps = 0;
  long long particles = 0;
  std::string frame_records;                                      ///< FrameWriter::records
  std::vector<std::pair<std::string, std::string>> mesh_records;  ///< (series, MeshWriter::records)
};

/// checkpoint_<substeps, 9 digits>.h5: names sort in the order written.
std::string checkpoint_name(long long steps);
/// The checkpoints in a folder (file names exactly checkpoint_<9 digits>.h5),
/// oldest first.
std::vector<std::string> list_checkpoints(const std::string& folder);

/// Writes sim's state with h's fields (path, time, steps and particles
/// are taken from sim) to `path` through path.tmp. Collective; throws
/// std::runtime_error.
void write_checkpoint(const std::string& path, sim::Simulation& sim, const CheckpointHeader& h);

/// The header of `file`: a checkpoint, or an output folder (its newest
/// checkpoint). Not collective (every rank reads it). Throws
/// core::InputError naming the file: missing, not HDF5, truncated, not a
/// checkpoint, another format version.
CheckpointHeader read_checkpoint_header(const std::string& file);

/// Restores h's particles and carried state into sim, built from h's scene
/// with Simulation::Start::Restore, then Simulation::restored(). Collective;
/// throws core::InputError on every rank when the file is damaged (a
/// checksum fails) or does not fit the scene.
void read_checkpoint(const CheckpointHeader& h, sim::Simulation& sim);

}  // namespace ghostflip::io
