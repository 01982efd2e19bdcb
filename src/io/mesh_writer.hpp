#pragma once
// Mesh series of the stages (stage::MeshOutput): per frame one VTK poly data
// piece per rank (<series>/<series>_<frame>_<rank>.vtp), a parallel summary
// <series>_<frame>.pvtp that names every piece, and <series>.pvd, the time
// series ParaView opens. The summary is written after every piece is
// complete and the .pvd lists only frames whose summary exists, each under a
// temporary name first: an interrupted run leaves a series of whole frames.
#include <string>
#include <utility>
#include <vector>

#include "decomposition/decomposition.hpp"
#include "src/core/log.hpp"

class vtkPolyData;

namespace ghostflip::io {

using decomposition::Decomposition;

class MeshWriter {
 public:
  /// Collective. Removes the files of an earlier run of this series in the
  /// folder. pipeline: stored in every file.
  MeshWriter(const std::string& folder, const std::string& series, const Decomposition& dec,
             const std::string& pipeline);
  /// Writes this rank's piece (event gf<Series>Write) as frame `frame` at time t. Collective.
  void write(vtkPolyData* piece, int frame, double t);
  /// The files of frame `frame` (every rank's piece) and the series,
  /// relative to the folder; the series folder ends in '/'. Not collective.
  std::vector<std::string> files(int frame) const;
  /// The series written so far (rank 0's), as text for a checkpoint, and
  /// the same restored on a restart.
  std::string records() const;
  void resume(const std::string& records);
  const std::string& series() const { return series_; }

 private:
  std::string piece_name(int frame, int rank) const;
  const Decomposition& dec_;
  std::string folder_, series_, pipeline_;
  std::vector<std::pair<double, std::string>> frames_;  ///< (time, .pvtp name)
  core::Event event_;                                   ///< gf<Series>Write
};

}  // namespace ghostflip::io
