#pragma once
// Surface output: per frame one VTK poly data piece per rank
// (surface/surface_<frame>_<rank>.vtp), a parallel summary surface_<frame>.pvtp
// that names every piece, and surface.pvd, the time series ParaView opens.
// The summary is written after every piece is complete and surface.pvd lists
// only frames whose summary exists, each under a temporary name first: an
// interrupted run leaves a series of whole frames.
#include <string>
#include <utility>
#include <vector>

#include "src/surface/surface.hpp"

namespace ghostflip {

class SurfaceWriter {
 public:
  /// Collective. Removes the surface files of an earlier run in the folder.
  /// pipeline: Simulation::pipeline(), stored in every surface file.
  SurfaceWriter(const Scene& scene, const Decomposition& dec, const std::string& pipeline);
  /// Writes the stage's last mesh as frame `frame` at time t. Collective.
  void write(const SurfaceStage& surface, int frame, double t);

 private:
  const Decomposition& dec_;
  std::string folder_, pipeline_;
  std::vector<std::pair<double, std::string>> frames_;  ///< (time, .pvtp name)
};

}  // namespace ghostflip
