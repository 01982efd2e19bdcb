#include "src/surface/surface.hpp"

#include <vtkCellArray.h>
#include <vtkCellData.h>
#include <vtkDataArray.h>
#include <vtkDoubleArray.h>
#include <vtkFlyingEdges3D.h>
#include <vtkIdList.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkPolyDataConnectivityFilter.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <stdexcept>
#include <utility>

#include "src/particles/neighbour_grid.hpp"
#include "src/surface/factory.hpp"

namespace ghostflip::surface {

using core::Box3i;
using core::Index3;
using core::Phase;
using grid::for_each;

double calibrated_radius(double R) {
  // Units of d0. The block's face is the plane z = 0, its particle layers lie
  // at z = -(k + 1/2); the evaluation point sits on the face at one of 4 x 4
  // lateral offsets against the lattice columns.
  const int n = static_cast<int>(std::ceil(R)) + 1;
  double sum = 0;
  int count = 0;
  for (int oy = 0; oy < 4; ++oy)
    for (int ox = 0; ox < 4; ++ox) {
      double sw = 0, s[3] = {0, 0, 0};
      for (int k = 0; k <= n; ++k)
        for (int j = -n; j <= n; ++j)
          for (int i = -n; i <= n; ++i) {
            const double p[3] = {i + 0.5 - ox / 4.0, j + 0.5 - oy / 4.0, -(k + 0.5)};
            const double s2 = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) / (R * R);
            if (s2 >= 1) continue;
            const double w = (1 - s2) * (1 - s2) * (1 - s2);
            sw += w;
            for (int a = 0; a < 3; ++a) s[a] += w * p[a];
          }
      sum += std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]) / sw;
      ++count;
    }
  return sum / count;
}

double anisotropic_metric(const double* c, double k_r, double* m) {
  Eigen::Matrix3d C;
  C << c[0], c[3], c[4], c[3], c[1], c[5], c[4], c[5], c[2];
  const double scale = C.trace();
  if (!(scale > 0)) {
    m[0] = m[1] = m[2] = 1;
    m[3] = m[4] = m[5] = 0;
    return 1;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(C);  // eigenvalues ascending
  const double s1 = es.eigenvalues()(2);
  double s[3];
  for (int k = 0; k < 3; ++k) s[k] = std::max(es.eigenvalues()(k), s1 / k_r);
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d e = es.eigenvectors().col(k);
    M += e * e.transpose() / std::sqrt(s[k] / s[0]);  // s[0]: the clamped smallest
  }
  m[0] = M(0, 0);
  m[1] = M(1, 1);
  m[2] = M(2, 2);
  m[3] = M(0, 1);
  m[4] = M(0, 2);
  m[5] = M(1, 2);
  return std::sqrt(s[2] / s[0]);
}

SurfaceStage::SurfaceStage(const SurfaceParams& params, const stage::Constants& constants, const Decomposition& dec,
                           Particles& p)
    : prm_(params),
      d0_(constants.d0),
      dec_(dec),
      grid_(dec, params.factor),
      phi_(grid_.make_field(0.0)),
      mesh_(vtkSmartPointer<vtkPolyData>::New()) {
  static constexpr const char* kNames[6] = {"covariance_xx", "covariance_yy", "covariance_zz",
                                            "covariance_xy", "covariance_xz", "covariance_yz"};
  if (prm_.anisotropic)
    for (size_t q = 0; q < covariance_.size(); ++q) covariance_[q] = p.add(kNames[q], particles::Output::Hidden);
  R_ = prm_.kernel_radius * d0_;
  r_ = (prm_.radius > 0 ? prm_.radius : calibrated_radius(prm_.kernel_radius)) * d0_;
  max_axis_ = anisotropic() ? std::sqrt(prm_.max_stretch) : 1.0;
}

SurfaceStage::~SurfaceStage() = default;

std::string SurfaceStage::describe() const {
  char b[256], kind[64] = "isotropic";
  if (anisotropic()) std::snprintf(kind, sizeof kind, "anisotropic k_r %g", prm_.max_stretch);
  const double d0 = d0_;
  std::snprintf(b, sizeof b, "surface (factor %d, h %.4g m, R %.3g d0, r %.3g d0, %s)", grid_.factor(), grid_.spacing(),
                R_ / d0, r_ / d0, kind);
  return b;
}

void SurfaceStage::covariance(Particles& p, const Field* liquid) {
  // Eq. 1-2 with W_smooth of the covariance radius, about the weighted mean.
  // A particle whose cell and every cell within the radius are liquid lies
  // in the bulk, where the covariance is isotropic: it keeps zero (the
  // identity metric) without the neighbour sum. Cells beyond a wall count as
  // liquid: the level set mirrors the particles there.
  const double h = prm_.covariance_radius * d0_, dx = dec_.geometry().dx;
  const Particles halo = dec_.gather_halo_particles(p, h);
  std::vector<const Vec3*> pos;
  pos.reserve(p.size() + halo.size());
  for (const Vec3& x : p.position) pos.push_back(&x);
  for (const Vec3& x : halo.position) pos.push_back(&x);
  const particles::NeighbourGrid grid(pos, 0.5 * h);
  const int R = static_cast<int>(std::ceil(h / dx));
  const Index3& n = dec_.geometry().cells;
  auto bulk = [&](const Vec3& x) {
    if (!liquid) return false;
    const Index3 c = dec_.cell_of(x);
    for (int k = c[2] - R; k <= c[2] + R; ++k)
      for (int j = c[1] - R; j <= c[1] + R; ++j)
        for (int i = c[0] - R; i <= c[0] + R; ++i) {
          if (i < 0 || j < 0 || k < 0 || i >= n[0] || j >= n[1] || k >= n[2]) continue;  // beyond a wall
          if (!liquid->ghosted().contains(i, j, k) || (*liquid)(i, j, k) >= 0) return false;
        }
    return true;
  };
  const double inv_h2 = 1 / (h * h);
  for (size_t i = 0; i < p.size(); ++i) {
    double c6[6] = {0, 0, 0, 0, 0, 0};
    if (!bulk(p.position[i])) {
      double ws = 0, m1[3] = {0, 0, 0}, m2[6] = {0, 0, 0, 0, 0, 0};
      const Vec3 xi = p.position[i];
      grid.query(xi, h, [&](unsigned j, double d2) {
        const double w = 1 - d2 * inv_h2;
        const Vec3 d = *pos[j] - xi;
        ws += w;
        for (int a = 0; a < 3; ++a) m1[a] += w * d[a];
        m2[0] += w * d.x * d.x;
        m2[1] += w * d.y * d.y;
        m2[2] += w * d.z * d.z;
        m2[3] += w * d.x * d.y;
        m2[4] += w * d.x * d.z;
        m2[5] += w * d.y * d.z;
      });
      const double mean[3] = {m1[0] / ws, m1[1] / ws, m1[2] / ws};
      const int ia[6] = {0, 1, 2, 0, 0, 1}, ib[6] = {0, 1, 2, 1, 2, 2};
      for (int q = 0; q < 6; ++q) c6[q] = m2[q] / ws - mean[ia[q]] * mean[ib[q]];
    }
    for (int q = 0; q < 6; ++q) p[covariance_[q]][i] = c6[q];
  }
}

void SurfaceStage::reconstruct(Particles& p, const Field* liquid) {
  {
    Phase ph(level_set_event_);
    if (anisotropic()) covariance(p, liquid);
    // Every owned node needs the particles within the largest kernel reach.
    const Particles halo = dec_.gather_halo_particles(p, R_ * max_axis_);
    level_set(p, halo);
    grid_.fill_halo(phi_);
  }
  Phase ph(mesh_event_);
  extract();
}

namespace {

/// Doubles of the Zhu & Bridson sums per node: sum w, sum w (x_i - node),
/// and for anisotropic kernels sum w M_i.
constexpr int sums_per_node(bool aniso) {
  return aniso ? 10 : 4;
}

/// Adds one particle (at x, metric m) to the sums of the nodes within reach.
template <bool Aniso>
inline void splat(const Vec3& x, const double* m, double reach, const Box3i& ob, double h, double inv_R2,
                  std::vector<double>& acc) {
  constexpr int W = sums_per_node(Aniso);
  const long long nx = ob.extent(0), nxy = nx * ob.extent(1);
  int lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::max(ob.lo[a], static_cast<int>(std::ceil((x[a] - reach) / h)));
    hi[a] = std::min(ob.hi[a] - 1, static_cast<int>(std::floor((x[a] + reach) / h)));
    if (lo[a] > hi[a]) return;
  }
  for (int k = lo[2]; k <= hi[2]; ++k) {
    const double dz = x.z - k * h;
    for (int j = lo[1]; j <= hi[1]; ++j) {
      const double dy = x.y - j * h;
      const long long row = (j - ob.lo[1]) * nx + (k - ob.lo[2]) * nxy - ob.lo[0];
      for (int i = lo[0]; i <= hi[0]; ++i) {
        const double dx = x.x - i * h;
        double s2;
        if constexpr (Aniso) {
          const double qx = m[0] * dx + m[3] * dy + m[4] * dz;
          const double qy = m[3] * dx + m[1] * dy + m[5] * dz;
          const double qz = m[4] * dx + m[5] * dy + m[2] * dz;
          s2 = (qx * qx + qy * qy + qz * qz) * inv_R2;
        } else {
          s2 = (dx * dx + dy * dy + dz * dz) * inv_R2;
        }
        if (s2 >= 1) continue;
        const double t = 1 - s2, w = t * t * t;  // Zhu & Bridson's kernel (1 - s^2)^3
        double* a = acc.data() + W * (row + i);
        a[0] += w;
        a[1] += w * dx;
        a[2] += w * dy;
        a[3] += w * dz;
        if constexpr (Aniso)
          for (int q = 0; q < 6; ++q) a[4 + q] += w * m[q];
      }
    }
  }
}

/// A particle's kernel metric (xx, yy, zz, xy, xz, yz) and its longest axis.
struct Metric {
  double m[6] = {1, 1, 1, 0, 0, 0}, axis = 1;
};

/// Splats the particles `which` of p, and their mirror images in the domain
/// walls they lie within reach of: a wall is not a free surface, so the
/// level set must not close there. With the images the liquid continues
/// through the wall, phi stays negative on it and the mesh ends open at the
/// wall, perpendicular to it.
template <bool Aniso>
void splat_particles(const Particles& p, const std::vector<Metric>& metric, const std::vector<unsigned>& which,
                     const Box3i& ob, double h, double R, double max_axis, const Vec3& L, std::vector<double>& acc) {
  const double inv_R2 = 1.0 / (R * R);
  const Metric iso;
  for (const unsigned n : which) {
    const Vec3& x = p.position[n];
    const double* m = Aniso ? metric[n].m : iso.m;
    const double reach = R * std::min(Aniso ? metric[n].axis : 1.0, max_axis);
    splat<Aniso>(x, m, reach, ob, h, inv_R2, acc);
    // Mirror planes within reach, per axis (none when the particle is far).
    double plane[3] = {0, 0, 0};
    int near_mask = 0;
    for (int a = 0; a < 3; ++a) {
      if (x[a] < reach)
        plane[a] = 0, near_mask |= 1 << a;
      else if (L[a] - x[a] < reach)
        plane[a] = L[a], near_mask |= 1 << a;
    }
    for (int sub = near_mask; sub > 0; sub = (sub - 1) & near_mask) {
      Vec3 y = x;
      double mm[6] = {m[0], m[1], m[2], m[3], m[4], m[5]};
      for (int a = 0; a < 3; ++a)
        if (sub & (1 << a)) y[a] = 2 * plane[a] - x[a];
      if constexpr (Aniso) {
        // The reflected metric P M P (P flips the mirrored axes): off-diagonal
        // entries change sign when exactly one of their two axes is flipped.
        const bool f0 = sub & 1, f1 = sub & 2, f2 = sub & 4;
        if (f0 != f1) mm[3] = -mm[3];
        if (f0 != f2) mm[4] = -mm[4];
        if (f1 != f2) mm[5] = -mm[5];
      }
      splat<Aniso>(y, mm, reach, ob, h, inv_R2, acc);
    }
  }
}

}  // namespace

void SurfaceStage::level_set(const Particles& own, const Particles& halo) {
  // phi(x) = |x - xbar| - rbar with xbar, rbar the kernel-weighted averages of
  // the particle positions and radii (Zhu & Bridson 2005, one radius r for
  // all). Anisotropic kernels measure the distance in the weighted average
  // metric Mbar: phi = |Mbar (x - xbar)| - r, so a sheet keeps thickness 2r
  // across it while the kernels reach farther along it. Particles splat
  // into the owned nodes within their reach (scatter: no neighbour search).
  //
  // The sums take 4 doubles per node (10 anisotropic); they are made slab by
  // slab of kSlab node planes, so they never take more than a slab's worth
  // (the rank's whole block would need 5 to 10 times the level set itself).
  // Each particle is binned once to the slabs its reach (and that of its
  // image in a z wall) overlaps; one touching two slabs is splatted twice,
  // each time clipped to the slab. Its kernel metric is computed once.
  constexpr int kSlab = 32;
  const Box3i ob = grid_.owned();
  const bool an = anisotropic();
  const int W = sums_per_node(an);
  const double h = grid_.spacing(), k_r = prm_.max_stretch;
  const Vec3 L = dec_.geometry().size();
  const double reach = R_ * max_axis_;
  const int slabs = (ob.extent(2) + kSlab - 1) / kSlab;
  const Particles* sets[2] = {&own, &halo};
  std::vector<std::vector<unsigned>> bins[2];
  std::vector<Metric> metric[2];
  for (int q = 0; q < 2; ++q) {
    bins[q].resize(slabs);
    const Particles& p = *sets[q];
    if (an) {
      metric[q].resize(p.size());
      for (size_t n = 0; n < p.size(); ++n) {
        double c[6];
        for (int e = 0; e < 6; ++e) c[e] = p[covariance_[e]][n];
        metric[q][n].axis = anisotropic_metric(c, k_r, metric[q][n].m);
      }
    }
    for (size_t n = 0; n < p.size(); ++n) {
      const double z = p.position[n].z;
      double lo = z - reach, hi = z + reach;
      if (z < reach) lo = -z - reach;                 // its image in z = 0
      if (L.z - z < reach) hi = 2 * L.z - z + reach;  // in z = L
      const int k0 = std::max(ob.lo[2], static_cast<int>(std::ceil(lo / h)));
      const int k1 = std::min(ob.hi[2] - 1, static_cast<int>(std::floor(hi / h)));
      for (int b = (k0 - ob.lo[2]) / kSlab; k0 <= k1 && b <= (k1 - ob.lo[2]) / kSlab; ++b)
        bins[q][b].push_back(static_cast<unsigned>(n));
    }
  }
  std::vector<double> acc;
  for (int b = 0; b < slabs; ++b) {
    Box3i box = ob;
    box.lo[2] = ob.lo[2] + b * kSlab;
    box.hi[2] = std::min(ob.hi[2], box.lo[2] + kSlab);
    acc.assign(static_cast<size_t>(box.volume()) * W, 0.0);
    for (int q = 0; q < 2; ++q) {
      if (an)
        splat_particles<true>(*sets[q], metric[q], bins[q][b], box, h, R_, max_axis_, L, acc);
      else
        splat_particles<false>(*sets[q], metric[q], bins[q][b], box, h, R_, max_axis_, L, acc);
    }
    long long n = 0;
    for_each(box, [&](int i, int j, int k) {
      // Nodes no kernel reaches are outside, at the largest reach (beyond any
      // value phi takes near a particle), so no spurious crossing.
      const double* a = acc.data() + W * n++;
      double v = reach;
      if (a[0] > 0) {
        const double ex = a[1] / a[0], ey = a[2] / a[0], ez = a[3] / a[0];  // xbar - node
        if (an) {
          const double* m = a + 4;
          const double qx = (m[0] * ex + m[3] * ey + m[4] * ez) / a[0];
          const double qy = (m[3] * ex + m[1] * ey + m[5] * ez) / a[0];
          const double qz = (m[4] * ex + m[5] * ey + m[2] * ez) / a[0];
          v = std::sqrt(qx * qx + qy * qy + qz * qz) - r_;
        } else {
          v = std::sqrt(ex * ex + ey * ey + ez * ez) - r_;
        }
      }
      phi_(i, j, k) = v;
    });
  }
}

void SurfaceStage::extract() {
  // This rank's fine cells: nodes from its first owned one to the neighbour's
  // first (a ghost node), or to the domain's last node.
  const Box3i ob = grid_.owned();
  const Index3& nc = grid_.cells();
  int ext[6];
  for (size_t a = 0; a < 3; ++a) {
    ext[2 * a] = ob.lo[a];
    ext[2 * a + 1] = std::min(ob.hi[a], nc[a]);
  }
  vtkNew<vtkImageData> img;
  img->SetExtent(ext);
  img->SetOrigin(0, 0, 0);  // one origin and global indices: shared nodes get equal coordinates
  const double h = grid_.spacing();
  img->SetSpacing(h, h, h);
  // Flying edges orients its triangles towards decreasing values: fed -phi
  // (positive inside) they face out of the liquid.
  vtkNew<vtkDoubleArray> s;
  s->SetName("phi");
  s->SetNumberOfTuples(img->GetNumberOfPoints());
  vtkIdType n = 0;
  for (int k = ext[4]; k <= ext[5]; ++k)
    for (int j = ext[2]; j <= ext[3]; ++j)
      for (int i = ext[0]; i <= ext[1]; ++i) s->SetValue(n++, -phi_(i, j, k));  // -phi: outward triangles
  img->GetPointData()->SetScalars(s);
  vtkNew<vtkFlyingEdges3D> fe;
  fe->SetInputData(img);
  fe->SetValue(0, 0.0);
  fe->ComputeNormalsOff();
  fe->ComputeGradientsOff();
  fe->ComputeScalarsOff();
  fe->Update();
  mesh_ = vtkSmartPointer<vtkPolyData>::New();
  mesh_->ShallowCopy(fe->GetOutput());
  remove_small_voids();
  measure();
}

void SurfaceStage::remove_small_voids() {
  // A closed component of this rank's piece that encloses air (its signed
  // volume, with the triangles facing out of the liquid, is negative) and
  // less than min_void particle volumes d0^3 is a gap between particles
  // below their resolution, not a bubble (the solver has no air phase to
  // keep one): it goes. Larger ones stay and are counted. A component that
  // crosses to another rank's piece, or ends on a wall, is open here and
  // stays as it is.
  if (mesh_->GetNumberOfCells() == 0) {  // nothing here (the counts are still collective)
    voids_ = dec_.sum(0LL);
    dropped_ = dec_.sum(0LL);
    return;
  }
  vtkNew<vtkPolyDataConnectivityFilter> conn;
  conn->SetInputData(mesh_);
  conn->SetExtractionModeToAllRegions();
  conn->ColorRegionsOn();
  conn->Update();
  vtkPolyData* out = conn->GetOutput();
  const int regions = conn->GetNumberOfExtractedRegions();
  // The region of a triangle: that of its points (VTK colours the points).
  vtkDataArray* rid = out->GetPointData()->GetArray("RegionId");
  if (!rid) throw std::logic_error("vtkPolyDataConnectivityFilter gave no RegionId");
  std::vector<double> volume(static_cast<size_t>(regions), 0.0);
  std::vector<std::map<std::pair<vtkIdType, vtkIdType>, int>> edges(static_cast<size_t>(regions));
  vtkCellArray* polys = out->GetPolys();
  vtkNew<vtkIdList> ids;
  vtkIdType cell = 0;
  for (polys->InitTraversal(); polys->GetNextCell(ids); ++cell) {
    if (ids->GetNumberOfIds() != 3) continue;
    const auto r = static_cast<size_t>(rid->GetTuple1(ids->GetId(0)));
    Vec3 v[3];
    for (int k = 0; k < 3; ++k) {
      double q[3];
      out->GetPoint(ids->GetId(k), q);
      v[k] = {q[0], q[1], q[2]};
      const vtkIdType a = ids->GetId(k), b = ids->GetId((k + 1) % 3);
      ++edges[r][{std::min(a, b), std::max(a, b)}];
    }
    volume[r] += dot(v[0], cross(v[1], v[2])) / 6.0;
  }
  const double limit = prm_.min_void * d0_ * d0_ * d0_;
  std::vector<char> drop(static_cast<size_t>(regions), 0);
  long long voids = 0, dropped = 0;
  for (size_t r = 0; r < drop.size(); ++r) {
    bool closed = true;
    for (const auto& [e, n] : edges[r]) closed = closed && n == 2;
    if (!closed || volume[r] >= 0) continue;
    if (-volume[r] < limit) {
      drop[r] = 1;
      ++dropped;
    } else {
      ++voids;
    }
  }
  voids_ = dec_.sum(voids);
  dropped_ = dec_.sum(dropped);
  if (dropped == 0) return;
  vtkNew<vtkCellArray> kept;
  cell = 0;
  for (polys->InitTraversal(); polys->GetNextCell(ids); ++cell)
    if (ids->GetNumberOfIds() == 3 && !drop[static_cast<size_t>(rid->GetTuple1(ids->GetId(0)))])
      kept->InsertNextCell(ids);
  vtkNew<vtkPolyData> clean;
  clean->SetPoints(out->GetPoints());
  clean->SetPolys(kept);
  mesh_ = vtkSmartPointer<vtkPolyData>::New();
  mesh_->ShallowCopy(clean);
}

void SurfaceStage::measure() {
  // Area and the divergence-theorem volume (1/3 of the integral of x.n).
  // Where the liquid touches a wall at x_a = L_a the mesh is open; the patch
  // of wall it leaves (phi < 0 there) closes it and adds L_a/3 times its
  // area. Walls at x_a = 0 add nothing (x.n = 0 on them).
  const Box3i ob = grid_.owned();
  const Index3& nc = grid_.cells();
  const double h = grid_.spacing();
  double sums[2] = {0, 0};
  vtkCellArray* polys = mesh_->GetPolys();
  vtkNew<vtkIdList> ids;
  long long tris = 0;
  for (polys->InitTraversal(); polys->GetNextCell(ids);) {
    if (ids->GetNumberOfIds() != 3) continue;
    Vec3 v[3];
    for (int c = 0; c < 3; ++c) {
      double q[3];
      mesh_->GetPoint(ids->GetId(c), q);
      v[c] = {q[0], q[1], q[2]};
    }
    ++tris;
    sums[0] += 0.5 * norm(cross(v[1] - v[0], v[2] - v[0]));
    sums[1] += dot(v[0], cross(v[1], v[2])) / 6.0;
  }
  const Box3i cells = grid_.cells_owned();
  for (int a = 0; a < 3; ++a) {
    if (ob.hi[a] != nc[a] + 1) continue;  // this rank does not hold the wall x_a = L_a
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    for (int v = cells.lo[c]; v < cells.hi[c]; ++v)
      for (int u = cells.lo[b]; u < cells.hi[b]; ++u) {
        // The square's corners in order, and the part with phi < 0 cut out by
        // linear interpolation along its edges (as the mesh's rim is).
        double f[4], pu[4] = {0, 1, 1, 0}, pv[4] = {0, 0, 1, 1};
        for (int q = 0; q < 4; ++q) {
          Index3 node;
          node[a] = nc[a];
          node[b] = u + static_cast<int>(pu[q]);
          node[c] = v + static_cast<int>(pv[q]);
          f[q] = phi_(node[0], node[1], node[2]);
        }
        double poly[8][2];
        int m = 0;
        for (int q = 0; q < 4; ++q) {
          const int r = (q + 1) % 4;
          if (f[q] < 0) poly[m][0] = pu[q], poly[m][1] = pv[q], ++m;
          if ((f[q] < 0) != (f[r] < 0)) {
            const double t = f[q] / (f[q] - f[r]);
            poly[m][0] = pu[q] + t * (pu[r] - pu[q]);
            poly[m][1] = pv[q] + t * (pv[r] - pv[q]);
            ++m;
          }
        }
        double area2 = 0;
        for (int q = 0; q < m; ++q) area2 += poly[q][0] * poly[(q + 1) % m][1] - poly[(q + 1) % m][0] * poly[q][1];
        sums[1] += nc[a] * h / 3.0 * 0.5 * std::abs(area2) * h * h;
      }
  }
  dec_.sum(sums, 2);
  measures_.triangles = dec_.sum(tris);
  measures_.area = sums[0];
  measures_.volume = sums[1];
}

std::vector<stage::Column> SurfaceStage::columns() const {
  return {{"surface_triangles", "triangles", "", 12},
          {"surface_area", "area", "m^2"},
          {"surface_volume", "volume", "m^3"},
          {"surface_voids", "voids", "", 12},
          {"surface_voids_removed"}};
}

std::vector<double> SurfaceStage::values(const stage::FluidState&) {
  return {static_cast<double>(measures_.triangles), measures_.area, measures_.volume, static_cast<double>(voids_),
          static_cast<double>(dropped_)};
}

std::vector<stage::GridOutput> SurfaceStage::grid_outputs(const stage::FluidState&) const {
  if (!prm_.write_level_set) return {};
  // The surface grid's nodes: (nz+1, ny+1, nx+1) values, each from its owner.
  return {phi_output(stage::GridOutput::named("level_set", "surface", "phi"), grid_.owned())};
}

std::vector<stage::GridOutput> SurfaceStage::level_sets(const stage::FluidState&) const {
  // With the node halo, filled: the mesh is extracted over it.
  auto o = phi_output(stage::GridOutput::named("", "", "surface"), grid_.ghosted());
  o.held = grid_.ghosted();
  return {o};
}

stage::GridOutput SurfaceStage::phi_output(stage::GridOutput o, const core::Box3i& box) const {
  o.centring = stage::GridOutput::Centring::Node;
  o.cells = grid_.cells();
  o.spacing = grid_.spacing();
  o.owned = grid_.owned();
  o.values.reserve(static_cast<size_t>(box.volume()));
  for_each(box, [&](int i, int j, int k) { o.values.push_back(phi_(i, j, k)); });
  return o;
}

}  // namespace ghostflip::surface

extern "C" ghostflip::stage::Stage* ghostflip_vtk_make_surface_stage(const ghostflip::surface::SurfaceParams& params,
                                                                     const ghostflip::stage::Constants& constants,
                                                                     const ghostflip::decomposition::Decomposition& dec,
                                                                     ghostflip::particles::Particles& p) {
  return new ghostflip::surface::SurfaceStage(params, constants, dec, p);
}
