#pragma once
// Surface reconstruction (paper section 4, step 7): a level set from the
// particles on a grid finer than the FLIP grid (Zhu & Bridson 2005: the
// distance to a weighted average of the nearby particle positions, less a
// weighted average radius), optionally with kernels shaped by the sheet
// stage's covariance (after Yu & Turk 2013), and its zero isosurface extracted
// with VTK's flying edges, one piece per rank. The pieces meet exactly: each
// node's value is computed by its owner only and reaches the neighbours
// through the node halo of decomposition/, and every rank places the nodes by
// their global index on one origin.
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <string>

#include "decomposition/node_grid.hpp"
#include "src/core/log.hpp"
#include "src/stage/stage.hpp"
#include "src/surface/params.hpp"

namespace ghostflip::surface {

using core::Vec3;
using decomposition::Decomposition;
using decomposition::NodeGrid;
using grid::Field;
using particles::Particles;

/// The stage (effect surface; per written frame). With anisotropic kernels
/// it keeps each particle's neighbourhood covariance in six Hidden
/// attributes (so that halo copies carry it). Columns surface_triangles,
/// surface_area, surface_volume, surface_voids (closed air pockets of at
/// least min_void d0^3; one that crosses between ranks' pieces is not
/// counted) and surface_voids_removed; mesh series "surface"; with
/// write_level_set the grid field
/// /surface/phi (series level_set). Events gfSurfaceLevelSet, gfSurfaceMesh.
class SurfaceStage : public stage::Stage {
 public:
  /// Collective.
  SurfaceStage(const SurfaceParams& params, const stage::Constants& constants, const Decomposition& dec, Particles& p);
  ~SurfaceStage();
  SurfaceStage(const SurfaceStage&) = delete;
  SurfaceStage& operator=(const SurfaceStage&) = delete;

  std::string name() const override { return "surface"; }
  std::string describe() const override;
  When when() const override { return When::Frame; }
  void run(stage::FluidState& s) override { reconstruct(s.particles, &s.phi); }
  std::vector<stage::Column> columns() const override;
  std::vector<double> values(const stage::FluidState& s) override;
  std::vector<stage::GridOutput> grid_outputs(const stage::FluidState& s) const override;
  std::vector<stage::MeshOutput> meshes() const override { return {{"surface", mesh_}}; }
  /// The level set as grid "surface" (whether or not write_level_set).
  std::vector<stage::GridOutput> level_sets(const stage::FluidState& s) const override;

  /// Covariance (anisotropic kernels), level set, node halo, isosurface of
  /// this rank's block. liquid: the FLIP grid's liquid cells (phi < 0, halos
  /// filled), where the bulk's particles get isotropic kernels without their
  /// covariance; null: every particle's covariance. Collective.
  void reconstruct(Particles& p, const Field* liquid = nullptr);

  const NodeGrid& grid() const { return grid_; }
  /// phi on this rank's nodes (owned and ghost; m; negative inside).
  const Field& level_set() const { return phi_; }
  /// This rank's piece of the mesh (triangles, point coordinates in m).
  vtkPolyData* mesh() const { return mesh_; }
  /// Of the last reconstruction, over all ranks.
  const SurfaceMeasures& measures() const { return measures_; }
  /// Closed air pockets of the last reconstruction kept (at least min_void
  /// d0^3) and removed, over all ranks.
  long long voids() const { return voids_; }
  long long voids_removed() const { return dropped_; }
  /// Particle radius r and kernel radius R in m.
  double radius() const { return r_; }
  double kernel_radius() const { return R_; }
  bool anisotropic() const { return static_cast<bool>(covariance_[0]); }

 private:
  /// Each owned particle's covariance (Eq. 1-2, radius covariance_radius)
  /// into the covariance attributes. Collective (one halo gather).
  void covariance(Particles& p, const Field* liquid);
  void level_set(const Particles& own, const Particles& halo);
  /// o (named) with phi on the nodes of `box` (x fastest) and the lattice.
  stage::GridOutput phi_output(stage::GridOutput o, const core::Box3i& box) const;
  void extract();
  /// Area and volume of the mesh (measures_). Collective.
  void measure();
  /// Removes this piece's closed air pockets below min_void d0^3 and counts
  /// the rest (voids_, dropped_). Collective (the counts).
  void remove_small_voids();

  SurfaceParams prm_;
  double d0_;
  const Decomposition& dec_;
  NodeGrid grid_;
  std::array<particles::Attribute, 6> covariance_{};
  double R_ = 0, r_ = 0, max_axis_ = 1;
  Field phi_;
  vtkSmartPointer<vtkPolyData> mesh_;
  SurfaceMeasures measures_;
  long long voids_ = 0, dropped_ = 0;  ///< closed air pockets kept and removed, all ranks
  core::Event level_set_event_{"gfSurfaceLevelSet"}, mesh_event_{"gfSurfaceMesh"};
};

/// r such that the level set of a seeded block (a cubic lattice of spacing
/// d0, kernel radius R in units of d0) is zero on the block's face, averaged
/// over the lateral offsets of the evaluation point: the face lies d0/2
/// beyond the last particle layer, the weighted average position inside it.
double calibrated_radius(double kernel_radius);

/// The metric of an anisotropic kernel from a covariance C (xx, yy, zz, xy,
/// xz, yz): M = sum_k e_k e_k^T / a_k with axes a_k = sqrt(s_k / s_3) over the
/// eigenvalues s_k of C clamped below at s_1 / k_r (Yu & Turk's k_r), so the
/// thinnest axis is the isotropic one and the others stretch along the
/// sheet up to sqrt(k_r). A zero C (lone or bulk particle) gives the identity.
/// Returns the largest axis; m gets xx, yy, zz, xy, xz, yz.
double anisotropic_metric(const double* C, double k_r, double* m);

}  // namespace ghostflip::surface
