#pragma once
// The one writer of a run, produced from the stages' declarations: frames
// (HDF5 + XDMF, io/frame_writer.hpp), the stages' mesh series
// (io/mesh_writer.hpp), stats.csv (the core columns, then every stage's in
// pipeline order) and the progress line on standard output. A stage added to
// the registry appears in all of them without a change here.
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "src/io/checkpoint.hpp"
#include "src/io/files.hpp"
#include "src/io/frame_writer.hpp"
#include "src/io/mesh_writer.hpp"
#include "src/io/vdb_writer.hpp"
#include "src/sim/simulation.hpp"

namespace ghostflip::io {

class Output {
 public:
  /// Collective. Prepares the output folder: stats.csv with its header (its
  /// first line "# <name>: pipeline: ...", a comment readers skip), and the
  /// frame and mesh writers when output.frames is on. resume: the
  /// checkpoint a restart goes on from; then the folder keeps what the run
  /// wrote up to it (stats.csv up to its frame, the series, the manifest)
  /// and loses the checkpoints after it, which the restart supersedes.
  Output(const scene::Scene& scene, const Decomposition& dec, const sim::Simulation& sim,
         const CheckpointHeader* resume = nullptr);

  /// Frame `frame` of `frames`: runs the per-frame stages and writes the
  /// frame (with output.frames), appends its stats.csv row and prints its
  /// progress line (rank 0). substeps, wall: the frame's substeps and their
  /// wall time (s); elapsed: since the first frame (s), for the ETA. Collective.
  void frame(sim::Simulation& sim, int frame, int frames, long long substeps, double wall, double elapsed);

  /// Writes checkpoint_<substeps>.h5 of sim's state, `frame` the last frame
  /// written and `substeps` the substeps since; removes the older ones
  /// beyond output.checkpoint_keep. Returns its path. Collective.
  std::string checkpoint(sim::Simulation& sim, int frame, long long substeps);
  /// The PETSc options stored in every checkpoint (the app sets them).
  void set_petsc_options(std::string options) { petsc_options_ = std::move(options); }

  /// The stats.csv header (core columns, then the stages').
  const std::string& header() const { return header_; }

 private:
  void progress(const sim::Simulation& sim, const sim::StepStats& st, const std::vector<std::vector<double>>& values,
                const decomposition::Imbalance& imbalance, int frame, int frames, long long substeps, double wall,
                double elapsed) const;
  const scene::Scene& scene_;
  const Decomposition& dec_;
  int first_frame_ = 0;
  std::string petsc_options_;  ///< the frame the run started after (the ETA counts from it)
  core::Event checkpoint_event_{"gfCheckpoint"};
  std::string stats_path_, header_;
  std::unique_ptr<FrameWriter> frames_;
  std::unique_ptr<VdbWriter> vdb_;                   ///< with output.vdb (built with GHOSTFLIP_OPENVDB only)
  std::vector<std::unique_ptr<MeshWriter>> meshes_;  ///< one per stage mesh, in stages order
  std::unique_ptr<Manifest> manifest_;               ///< rank 0: the files this run wrote
};

/// "42s" or "3m05s".
std::string format_seconds(double s);

}  // namespace ghostflip::io
