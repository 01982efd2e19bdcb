#pragma once
// Frames of a run: per frame one HDF5 file written collectively by all ranks
// (the particles with every written attribute, and the grid fields the
// stages declare), and the XDMF series that ParaView opens directly: the
// particles (<name>.xmf) and one per grid series (<name>_<series>.xmf). Every
// file is written under a temporary name and renamed when complete, so an
// interrupted run leaves only whole frames.
#include <string>
#include <vector>

#include "src/core/log.hpp"
#include "src/sim/simulation.hpp"

namespace ghostflip::io {

using decomposition::Decomposition;

class FrameWriter {
 public:
  /// Collective. Creates the output folder (io::Manifest removes an earlier
  /// run's files). pipeline: stored in every file (an HDF5 attribute; XDMF
  /// Information).
  FrameWriter(const scene::Scene& scene, const Decomposition& dec, const std::string& pipeline);

  /// Writes frame `frame` at time t. Collective.
  void write(const sim::Simulation& sim, int frame, double t);
  /// The files written up to frame `frame` that it touched, relative to the
  /// folder (the frame's HDF5 file, the XDMF series). Not collective.
  std::vector<std::string> files(int frame) const;
  /// The series written so far, as text (a checkpoint stores it), and the
  /// same restored on a restart, so that the XDMF series keeps the frames
  /// before it. resume throws std::runtime_error on text it did not write.
  std::string records() const;
  void resume(const std::string& records);

 private:
  /// What the XDMF series need of a written frame.
  struct Lattice {
    std::string series, group, name;
    stage::GridOutput::Centring centring;
    stage::GridOutput::Type type;
    core::Index3 cells;
    double spacing;
  };
  struct Record {
    int frame = 0;
    double time = 0;
    long long particles = 0;
    std::string file;                     ///< HDF5 file name, relative to the folder
    std::vector<std::string> attributes;  ///< written particle attributes
    std::vector<Lattice> fields;
  };
  void write_xdmf() const;
  std::string xdmf_particles(const Record& r) const;
  std::string xdmf_lattice(const Record& r, const std::string& series) const;

  const scene::Scene& scene_;
  const Decomposition& dec_;
  std::string folder_, pipeline_;
  std::vector<Record> frames_;
  core::Event event_{"gfOutput"};
};

}  // namespace ghostflip::io
