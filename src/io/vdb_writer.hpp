#pragma once
// OpenVDB frames (output.vdb = true): per written frame one file
// frame_NNNNN.vdb, beside the HDF5 frame, that Houdini, Blender and the
// OpenVDB tools open directly:
//   - "points": a points grid (PointDataGrid) of every particle, voxel size
//     the FLIP cell, with the attributes P (position), v (velocity), mass,
//     id and, where the stages run, ghost_mass and thin;
//   - "surface" (with the surface effect): the surface stage's level set as
//     a narrow-band FloatGrid of class level set, voxel size the surface
//     grid's spacing: the nodes next to a sign change keep the stage's
//     values (so the zero crossing is the mesh's), the others within
//     LEVEL_SET_HALF_WIDTH (3) voxels hold the distance from those (fast
//     marching), the rest is the background (+3 voxels outside, -3 inside
//     after a signed flood fill).
// Each rank packs its own particles and its owned nodes near the surface;
// rank 0 gathers them and writes the one file, as frame_NNNNN.vdb.tmp
// renamed when closed (the rule of every output). Gathering to one rank is
// what a one-file-per-frame format costs: rank 0 holds the frame's points
// (48 bytes each) while it writes them. Only compiled with
// GHOSTFLIP_OPENVDB (CMake option of the same name).
#include <string>

#include "src/core/log.hpp"
#include "src/sim/simulation.hpp"

namespace ghostflip::io {

class VdbWriter {
 public:
  /// Not collective. dx: the FLIP grid's cell (the points grid's voxel);
  /// pipeline and scene: stored as file metadata.
  VdbWriter(std::string folder, const decomposition::Decomposition& dec, double dx, std::string pipeline,
            std::string scene);

  /// Writes frame `frame` at time t. Collective; throws std::runtime_error
  /// on every rank when rank 0 cannot write it (no file is left behind).
  void write(const sim::Simulation& sim, int frame, double t);
  /// "frame_00012.vdb".
  static std::string file_name(int frame);

 private:
  std::string folder_, pipeline_, scene_;
  const decomposition::Decomposition& dec_;
  double dx_;
  core::Event event_{"gfOutputVdb"};
  /// Within it: packing and gathering; rank 0's points grid, level sets
  /// (the fast marching), and compressing and writing the file.
  core::Event gather_event_{"gfVdbGather"}, points_event_{"gfVdbPoints"}, level_set_event_{"gfVdbLevelSet"},
      file_event_{"gfVdbFile"};
};

}  // namespace ghostflip::io
