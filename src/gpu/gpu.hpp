#pragma once
// The CUDA per-rank kernel path (CMake GHOSTFLIP_CUDA): one rank's particles
// and ghosted face fields resident on one GPU, and the kernels of the
// per-rank hot phases: P2G (Eq. 10 with the trilinear hat or W_sharp,
// Eq. 12, and the mass factor, m or m_G), G2P with the FLIP/PIC blend, the
// RK2 advection's midpoint step, and the pressure operator's 7-point
// stencil (the matrix-free system of pressure/multigrid.hpp). Data stay on
// the device between the kernels; only what a caller asks for crosses.
// Nothing here names MPI, PETSc or a CUDA type: the ranks stay in
// decomposition/, and a program built on this interface alone (tests/gpu/)
// runs on a machine with a GPU and no MPI or PETSc. The CPU references are
// transfer/kernels.hpp and the stencil's definition (FineOperator).
#include <cstddef>
#include <memory>
#include <string>

namespace ghostflip::gpu {

/// What the first CUDA device is, or why there is none.
struct DeviceInfo {
  bool present = false;
  std::string name;
  std::string why;  ///< no device: the reason (the build has no CUDA, the driver's error)
  int major = 0, minor = 0, multiprocessors = 0;
  double memory_gib = 0;
  /// Theoretical DRAM bandwidth in GB/s: 2 x memory clock x bus width
  /// (0 where the driver does not report them).
  double peak_gbs = 0;
};

/// Whether this build has the CUDA path (GHOSTFLIP_CUDA).
bool built();
/// The first CUDA device. Never throws. Not collective.
DeviceInfo probe();

/// A face or cell field's lattice on one rank: the ghosted box's first
/// index and extents (x fastest, as grid::BasicField), and the sample
/// offset along each axis (grid::sample_offset: 0 along a face field's
/// normal, 1/2 elsewhere).
struct Layout {
  int lo[3] = {0, 0, 0};
  int n[3] = {0, 0, 0};
  double offset[3] = {0.5, 0.5, 0.5};
  size_t size() const { return static_cast<size_t>(n[0]) * n[1] * n[2]; }
};

/// The P2G kernel (transfer::P2GKernel).
struct P2G {
  bool sharp = false;  ///< W_sharp (Eq. 12), else the trilinear hat
  double h = 0;        ///< W_sharp radius (m)
  double clamp = 0.1;  ///< W_sharp is evaluated at |r| >= clamp h
};

/// particles::NeighbourGrid as plain arrays (its cell(), origin(),
/// extent(), starts(), indices() and coordinate()).
struct Buckets {
  double cell = 0;
  int lo[3] = {0, 0, 0}, n[3] = {0, 0, 0};
  const unsigned* start = nullptr;                   ///< first slot of each bucket, n[0] n[1] n[2] + 1 values
  const unsigned* index = nullptr;                   ///< point index of each slot
  const double* x[3] = {nullptr, nullptr, nullptr};  ///< slot positions, per axis
  size_t points = 0;
};

/// The device copy of one rank's particles and fields. Every kernel returns
/// its own time on the device in milliseconds (CUDA events around it; no
/// transfer included). Throws std::runtime_error where there is no device
/// or a CUDA call fails.
class Resident {
 public:
  Resident();
  ~Resident();
  Resident(const Resident&) = delete;
  Resident& operator=(const Resident&) = delete;

  /// n particles: positions and velocities as 3n doubles (x, y, z of each,
  /// core::Vec3's layout), and the P2G mass factor.
  void set_particles(size_t n, const double* position, const double* velocity, const double* mass);
  void get_particles(double* position, double* velocity) const;
  size_t particles() const;

  /// The three face fields' lattices (once; allocates u, u_old, the P2G
  /// momentum and weight sums on the device).
  void set_faces(const Layout layout[3]);
  enum class Face { U, UOld, Momentum, Weight };
  void set_face(Face which, int axis, const double* values);
  void get_face(Face which, int axis, double* values) const;

  /// P2G of axis a: Momentum[a] = sum m u_a W, Weight[a] = sum m W over the
  /// samples in the ghosted box (both zeroed first), double atomics.
  double p2g(int axis, const P2G& kernel, double dx);
  /// G2P: v = flip (v + u(x) - u_old(x)) + (1 - flip) u(x).
  double g2p(double flip, double dx);
  /// x += dt u(x + dt/2 u(x)) through U (transfer::rk2_midpoint); the
  /// midpoints into `midpoints` when asked for (get_midpoints).
  double advect(double dt, double dx, bool keep_midpoints = false);
  void get_midpoints(double* midpoints) const;

  /// The pressure operator on a cell lattice: y = diag x - sum over the six
  /// faces of c x_neighbour, c[a] at (i, j, k) the coupling with
  /// (i, j, k) - e_a (0 where either side has no equation); y at the cells
  /// whose diag is nonzero, 0 elsewhere and on the box's outer layer.
  void set_operator(const Layout& cells, const double* diag, const float* const coupling[3]);
  double apply(const double* x, double* y);

  /// A neighbour grid over the rank's points (owned and halo copies), and
  /// a mass per slot for the sheets' density (Eq. 11; null: none).
  void set_buckets(const Buckets& buckets, const double* slot_mass = nullptr);
  /// Eq. 15 (ghost_mass/density.hpp): rho[i] for every point i < own, the
  /// fixed-point sum (multiples of 2^-50) of W_smooth of `radius` over the
  /// points of the bucket runs that meet its cube (NeighbourGrid::runs_near).
  double ghost_density(size_t own, double radius, double* rho);
  /// Eq. 1-3 and Eq. 11 (sheets/moments.hpp) for every point i < own:
  /// moments[11 i ...] = ws, rho, m1 (3), m2 (xx yy zz xy xz yz) under
  /// W_smooth of radius h, and ratio[i] = sigma3 / sigma1 of the covariance
  /// about the weighted mean (Eq. 4, the closed form for 3 x 3; 1 where ws
  /// is 0).
  double sheet_moments(size_t own, double h, double* moments, double* ratio);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ghostflip::gpu
