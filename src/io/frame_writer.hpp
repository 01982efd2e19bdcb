#pragma once
// Output of a run: per frame one HDF5 file written collectively by all ranks
// (particles and, if asked, grid fields), one XDMF time series that ParaView
// opens directly, and stats.csv. Every file is written under a temporary name
// and renamed when complete, so an interrupted run leaves only whole frames.
#include <string>
#include <vector>

#include "src/sim/simulation.hpp"

namespace ghostflip {

struct FrameRecord {
  int frame = 0;
  double time = 0;
  long long particles = 0;
  std::string file;  ///< HDF5 file name, relative to the output folder
  bool grid = false;
  bool level_set = false;  ///< /surface/phi on the surface grid's nodes
};

class FrameWriter {
 public:
  /// Collective. Prepares the output folder: creates it, removes the files of
  /// an earlier run of this writer there (frame_*.h5, *.xmf, stats.csv).
  /// extra_columns: stats.csv columns of the stages, after the core ones;
  /// pipeline: Simulation::pipeline(), stored in every file (stats.csv's
  /// first line, a '#' comment; an HDF5 attribute; XDMF Information).
  FrameWriter(const Scene& scene, const Decomposition& dec, const std::vector<std::string>& extra_columns,
              const std::string& pipeline);

  /// Writes frame `frame` at time t. Collective.
  void write(const Simulation& sim, int frame, double t);

  /// Appends a stats.csv row (rank 0 writes; collective for nothing).
  void append_stats(const std::string& row);

  const std::string& folder() const { return folder_; }
  static const char* stats_header();

 private:
  void write_xdmf() const;
  const Scene& scene_;
  const Decomposition& dec_;
  std::string folder_;
  std::vector<FrameRecord> frames_;
  std::string pipeline_;                 ///< Simulation::pipeline(), fixed for the run
  std::vector<std::string> attributes_;  ///< stage attributes of the particles
  Index3 surface_nodes_{0, 0, 0};        ///< surface grid cells (level set output)
  double surface_h_ = 0;
};

}  // namespace ghostflip
