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

#include <memory>
#include <string>

#include "decomposition/node_grid.hpp"
#include "src/scene/scene.hpp"

namespace ghostflip {

/// Global size of the surface of the last reconstruction.
struct SurfaceMeasures {
  long long triangles = 0;
  double area = 0;  ///< m^2
  /// Enclosed volume in m^3: the divergence theorem over the mesh, closed
  /// on the domain walls by the patches its boundary cuts out of them.
  double volume = 0;
};

class SurfaceStage {
 public:
  /// Collective. covariance_slot: first of the six covariance attributes of
  /// the sheet stage (SheetStage::keep_covariance) for anisotropic kernels,
  /// -1 for isotropic ones.
  SurfaceStage(const Scene& scene, const Decomposition& dec, long covariance_slot = -1);
  ~SurfaceStage();
  SurfaceStage(const SurfaceStage&) = delete;
  SurfaceStage& operator=(const SurfaceStage&) = delete;

  /// Level set, node halo, isosurface of this rank's block. Collective.
  void reconstruct(const Particles& p);

  const NodeGrid& grid() const { return grid_; }
  /// phi on this rank's nodes (owned and ghost; m; negative inside).
  const Field& level_set() const { return phi_; }
  /// This rank's piece of the mesh (triangles, point coordinates in m).
  vtkPolyData* mesh() const { return mesh_; }
  /// Of the last reconstruction, over all ranks.
  const SurfaceMeasures& measures() const { return measures_; }
  /// Particle radius r and kernel radius R in m.
  double radius() const { return r_; }
  double kernel_radius() const { return R_; }
  bool anisotropic() const { return cov_slot_ >= 0; }
  /// One line for the pipeline description.
  std::string describe() const;

 private:
  void level_set(const Particles& own, const Particles& halo);
  void extract();

  const Scene& scene_;
  const Decomposition& dec_;
  NodeGrid grid_;
  long cov_slot_;
  double R_ = 0, r_ = 0, max_axis_ = 1;
  Field phi_;
  vtkSmartPointer<vtkPolyData> mesh_;
  SurfaceMeasures measures_;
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

}  // namespace ghostflip
