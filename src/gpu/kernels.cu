// The CUDA kernels of gpu.hpp. Each mirrors its CPU reference operation for
// operation (transfer/kernels.cpp, grid/mac.hpp's stencil8 and blend8) and
// is compiled with --fmad=false (src/CMakeLists.txt), so that a particle's
// G2P and advection give the CPU's doubles exactly and a P2G term is the
// CPU's term: the sums differ only by the order of the atomic additions.
#include <cuda_runtime.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "src/gpu/gpu.hpp"

namespace ghostflip::gpu {

namespace {

void check(cudaError_t e, const char* what) {
  if (e != cudaSuccess) throw std::runtime_error(std::string("CUDA: ") + what + ": " + cudaGetErrorString(e));
}

/// A device buffer of n T.
template <class T>
struct Buffer {
  T* p = nullptr;
  size_t n = 0;
  Buffer() = default;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  ~Buffer() {
    if (p) cudaFree(p);
  }
  void resize(size_t count) {
    if (count == n) return;
    if (p) check(cudaFree(p), "cudaFree");
    p = nullptr;
    n = count;
    if (n) check(cudaMalloc(&p, n * sizeof(T)), "cudaMalloc");
  }
  void upload(const T* h, size_t count) {
    resize(count);
    if (n) check(cudaMemcpy(p, h, n * sizeof(T), cudaMemcpyHostToDevice), "upload");
  }
  void download(T* h) const {
    if (n) check(cudaMemcpy(h, p, n * sizeof(T), cudaMemcpyDeviceToHost), "download");
  }
};

/// A lattice as the kernels read it.
struct Lat {
  int lo[3], n[3];
  double off[3];
  long long nx, nxy;
};

Lat lat(const Layout& l) {
  Lat d{};
  for (int a = 0; a < 3; ++a) {
    d.lo[a] = l.lo[a];
    d.n[a] = l.n[a];
    d.off[a] = l.offset[a];
  }
  d.nx = l.n[0];
  d.nxy = static_cast<long long>(l.n[0]) * l.n[1];
  return d;
}

__device__ inline int floor_int(double x) {  // core::floor_int
  const int i = static_cast<int>(x);
  return i - (x < static_cast<double>(i));
}

__device__ inline long long at(const Lat& l, int i, int j, int k) {
  return (i - l.lo[0]) + l.nx * (j - l.lo[1]) + l.nxy * (k - l.lo[2]);
}

__device__ inline bool contains(const Lat& l, int i, int j, int k) {
  return i >= l.lo[0] && i < l.lo[0] + l.n[0] && j >= l.lo[1] && j < l.lo[1] + l.n[1] && k >= l.lo[2] &&
         k < l.lo[2] + l.n[2];
}

/// grid::stencil8 and grid::blend8: trilinear interpolation with the
/// indices clamped to the ghosted box.
__device__ inline double interpolate(const Lat& l, const double* f, const double x[3], double inv_dx) {
  int base[3];
  double w[3];
  for (int a = 0; a < 3; ++a) {
    const double gx = x[a] * inv_dx - l.off[a];
    int i = floor_int(gx);
    double t = gx - i;
    const int hi = l.lo[a] + l.n[a];
    if (i < l.lo[a]) {
      i = l.lo[a];
      t = 0;
    }
    if (i >= hi - 1) {
      i = hi - 2;
      t = (gx >= hi - 1) ? 1.0 : t;
    }
    base[a] = i;
    w[a] = t;
  }
  const double* p = f + at(l, base[0], base[1], base[2]);
  const long long sy = l.nx, sz = l.nxy;
  const double c00 = p[0] + w[0] * (p[1] - p[0]);
  const double c10 = p[sy] + w[0] * (p[sy + 1] - p[sy]);
  const double c01 = p[sz] + w[0] * (p[sz + 1] - p[sz]);
  const double c11 = p[sy + sz] + w[0] * (p[sy + sz + 1] - p[sy + sz]);
  const double c0 = c00 + w[1] * (c10 - c00);
  const double c1 = c01 + w[1] * (c11 - c01);
  return c0 + w[2] * (c1 - c0);
}

/// transfer::deposit_trilinear, one thread per particle.
__global__ void p2g_trilinear(size_t np, const double* __restrict__ x, const double* __restrict__ v,
                              const double* __restrict__ m, int axis, double inv_dx, Lat l, double* mom, double* wsum) {
  const size_t n = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x;
  if (n >= np) return;
  int base[3];
  double t[3];
  for (int c = 0; c < 3; ++c) {
    const double gx = x[3 * n + c] * inv_dx - l.off[c];
    base[c] = floor_int(gx);
    t[c] = gx - base[c];
  }
  const double mass = m[n], mu = mass * v[3 * n + axis];
  for (int dk = 0; dk < 2; ++dk)
    for (int dj = 0; dj < 2; ++dj) {
      const double wjk = (dj ? t[1] : 1 - t[1]) * (dk ? t[2] : 1 - t[2]);
      for (int di = 0; di < 2; ++di) {
        const int i = base[0] + di, j = base[1] + dj, k = base[2] + dk;
        if (!contains(l, i, j, k)) continue;
        // The CPU's interior path forms (1 - t0) * wjk and t0 * wjk; its
        // edge path the same product in another order, used only where a
        // sample is missing, which the comparison's particles avoid.
        const double w = (di ? t[0] : 1 - t[0]) * wjk;
        const long long r = at(l, i, j, k);
        atomicAdd(mom + r, w * mu);
        atomicAdd(wsum + r, w * mass);
      }
    }
}

/// transfer::deposit_sharp (W_sharp, Eq. 12), one thread per particle.
__global__ void p2g_sharp(size_t np, const double* __restrict__ x, const double* __restrict__ v,
                          const double* __restrict__ m, int axis, double dx, double h, double clamp, Lat l, double* mom,
                          double* wsum) {
  const size_t n = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x;
  if (n >= np) return;
  const double inv_dx = 1.0 / dx, hr = h * inv_dx;
  int lo[3], hi[3];
  double gx[3];
  for (int c = 0; c < 3; ++c) {
    gx[c] = x[3 * n + c] * inv_dx - l.off[c];
    lo[c] = max(l.lo[c], static_cast<int>(ceil(gx[c] - hr)));
    hi[c] = min(l.lo[c] + l.n[c] - 1, floor_int(gx[c] + hr));
  }
  const double mass = m[n], mu = mass * v[3 * n + axis];
  const double h2 = h * h, floor2 = clamp * clamp * h2;
  for (int kk = lo[2]; kk <= hi[2]; ++kk)
    for (int j = lo[1]; j <= hi[1]; ++j)
      for (int i = lo[0]; i <= hi[0]; ++i) {
        const double rx = (i - gx[0]) * dx, ry = (j - gx[1]) * dx, rz = (kk - gx[2]) * dx;
        const double r2 = rx * rx + ry * ry + rz * rz;
        if (r2 > h2) continue;
        const double w = h2 / fmax(r2, floor2) - 1;  // transfer::w_sharp
        if (w <= 0) continue;
        const long long r = at(l, i, j, kk);
        atomicAdd(mom + r, w * mu);
        atomicAdd(wsum + r, w * mass);
      }
}

struct Faces {
  Lat l[3];
  const double* u[3];
  const double* uo[3];
};

/// transfer::grid_to_particles.
__global__ void g2p_blend(size_t np, const double* __restrict__ x, double* v, Faces f, double flip, double inv_dx) {
  const size_t n = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x;
  if (n >= np) return;
  const double p[3] = {x[3 * n], x[3 * n + 1], x[3 * n + 2]};
  for (int a = 0; a < 3; ++a) {
    const double un = interpolate(f.l[a], f.u[a], p, inv_dx);
    const double uo = interpolate(f.l[a], f.uo[a], p, inv_dx);
    // Vec3 arithmetic of the CPU: flip * ((v + un) - uo) + (1 - flip) * un.
    v[3 * n + a] = flip * (v[3 * n + a] + un - uo) + (1 - flip) * un;
  }
}

/// transfer::rk2_midpoint.
__global__ void advect_rk2(size_t np, double* x, double* mid, Faces f, double dt, double inv_dx) {
  const size_t n = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x;
  if (n >= np) return;
  const double x0[3] = {x[3 * n], x[3 * n + 1], x[3 * n + 2]};
  double xm[3];
  for (int a = 0; a < 3; ++a) xm[a] = x0[a] + (0.5 * dt) * interpolate(f.l[a], f.u[a], x0, inv_dx);
  double x1[3];
  for (int a = 0; a < 3; ++a) x1[a] = x0[a] + dt * interpolate(f.l[a], f.u[a], xm, inv_dx);
  for (int a = 0; a < 3; ++a) {
    x[3 * n + a] = x1[a];
    if (mid) mid[3 * n + a] = xm[a];
  }
}

/// The 7-point operator, one thread per cell of the box.
__global__ void stencil(Lat l, const double* __restrict__ d, const float* __restrict__ cx, const float* __restrict__ cy,
                        const float* __restrict__ cz, const double* __restrict__ x, double* y) {
  const long long n = blockIdx.x * static_cast<long long>(blockDim.x) + threadIdx.x;
  const long long total = l.nxy * l.n[2];
  if (n >= total) return;
  const int i = static_cast<int>(n % l.nx), j = static_cast<int>((n / l.nx) % l.n[1]), k = static_cast<int>(n / l.nxy);
  if (i == 0 || j == 0 || k == 0 || i + 1 == l.n[0] || j + 1 == l.n[1] || k + 1 == l.n[2] || d[n] == 0) {
    y[n] = 0;
    return;
  }
  const long long sy = l.nx, sz = l.nxy;
  // In the order of the reference: low and high neighbour per axis.
  double s = static_cast<double>(cx[n]) * x[n - 1];
  s += static_cast<double>(cx[n + 1]) * x[n + 1];
  s += static_cast<double>(cy[n]) * x[n - sy];
  s += static_cast<double>(cy[n + sy]) * x[n + sy];
  s += static_cast<double>(cz[n]) * x[n - sz];
  s += static_cast<double>(cz[n + sz]) * x[n + sz];
  y[n] = d[n] * x[n] - s;
}

struct Grid {
  double cell;
  int lo[3], n[3];
  const unsigned* start;
  const unsigned* index;
  const double* x[3];
};

/// NeighbourGrid::runs_near: f(s0, s1) for each row of buckets along x whose
/// buckets meet the cube of half-width r around p.
template <class F>
__device__ inline void runs_near(const Grid& g, const double p[3], double r, F&& f) {
  int lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = max(0, floor_int((p[a] - r) / g.cell) - g.lo[a]);
    hi[a] = min(g.n[a] - 1, floor_int((p[a] + r) / g.cell) - g.lo[a]);
  }
  for (int k = lo[2]; k <= hi[2]; ++k)
    for (int j = lo[1]; j <= hi[1]; ++j) {
      const size_t row = static_cast<size_t>(g.n[0]) * (j + static_cast<size_t>(g.n[1]) * k);
      const unsigned s0 = g.start[row + lo[0]], s1 = g.start[row + hi[0] + 1];
      if (s0 < s1) f(s0, s1);
    }
}

/// ghost_mass::ghost_densities (Eq. 15), one thread per slot: the term
/// max(0, w) 2^50 rounded to an integer by adding 2^52 and reading the bits,
/// so the sum is exact and order-free.
__global__ void ghost_density_kernel(Grid g, size_t points, size_t own, double radius, double* rho) {
  const size_t s = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x;
  if (s >= points) return;
  const unsigned i = g.index[s];
  if (i >= own) return;
  const double inv_r2 = 1 / (radius * radius);
  const long long two52 = 0x4330000000000000LL;
  const double xa = g.x[0][s], ya = g.x[1][s], za = g.x[2][s];
  const double p[3] = {xa, ya, za};
  long long total = 0;
  runs_near(g, p, radius, [&](unsigned s0, unsigned s1) {
    for (unsigned k = s0; k < s1; ++k) {
      const double dx = xa - g.x[0][k], dy = ya - g.x[1][k], dz = za - g.x[2][k];
      const double w = 1 - (dx * dx + dy * dy + dz * dz) * inv_r2;
      const double v = (w + fabs(w)) * 0x1p49 + 0x1p52;
      total += __double_as_longlong(v) - two52;
    }
  });
  rho[i] = static_cast<double>(total) * 0x1p-50;
}

/// The extreme eigenvalues of a symmetric 3 x 3 matrix (xx yy zz xy xz yz)
/// by the closed form (Smith 1961): scaled by its largest entry, shifted by a
/// third of its trace, the roots of the characteristic cubic from its
/// trigonometric solution.
__device__ inline void extreme_eigenvalues(const double c[6], double& lo, double& hi) {
  double scale = 0;
  for (int q = 0; q < 6; ++q) scale = fmax(scale, fabs(c[q]));
  if (scale == 0) {
    lo = hi = 0;
    return;
  }
  double a00 = c[0] / scale, a11 = c[1] / scale, a22 = c[2] / scale;
  const double a01 = c[3] / scale, a02 = c[4] / scale, a12 = c[5] / scale;
  const double shift = (a00 + a11 + a22) / 3;
  a00 -= shift;
  a11 -= shift;
  a22 -= shift;
  const double c0 = a00 * a11 * a22 + 2 * a01 * a02 * a12 - a00 * a12 * a12 - a11 * a02 * a02 - a22 * a01 * a01;
  const double c1 = a00 * a11 - a01 * a01 + a00 * a22 - a02 * a02 + a11 * a22 - a12 * a12;
  const double c2 = a00 + a11 + a22;
  const double c2_3 = c2 / 3;
  const double a_3 = fmax((c2 * c2_3 - c1) / 3, 0.0);
  const double half_b = 0.5 * (c0 + c2_3 * (2 * c2_3 * c2_3 - c1));
  const double q = fmax(a_3 * a_3 * a_3 - half_b * half_b, 0.0);
  const double rho = sqrt(a_3), theta = atan2(sqrt(q), half_b) / 3;
  const double ct = cos(theta), st = sin(theta), s3 = sqrt(3.0);
  const double r0 = c2_3 - rho * (ct + s3 * st), r1 = c2_3 - rho * (ct - s3 * st), r2 = c2_3 + 2 * rho * ct;
  lo = (fmin(r0, fmin(r1, r2)) + shift) * scale;
  hi = (fmax(r0, fmax(r1, r2)) + shift) * scale;
}

/// sheets::accumulate over the runs near each point (Eq. 1-3, Eq. 11), the
/// covariance about the weighted mean (Eq. 1-2) and sigma3/sigma1 (Eq. 4).
__global__ void sheet_moments_kernel(Grid g, const double* __restrict__ mass, size_t points, size_t own, double h,
                                     double* moments, double* ratio) {
  const size_t s = blockIdx.x * static_cast<size_t>(blockDim.x) + threadIdx.x;
  if (s >= points) return;
  const unsigned i = g.index[s];
  if (i >= own) return;
  const double inv_h2 = 1 / (h * h);
  const double xi = g.x[0][s], yi = g.x[1][s], zi = g.x[2][s];
  const double p[3] = {xi, yi, zi};
  double m[11] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  runs_near(g, p, h, [&](unsigned s0, unsigned s1) {
    for (unsigned k = s0; k < s1; ++k) {
      const double dx = g.x[0][k] - xi, dy = g.x[1][k] - yi, dz = g.x[2][k] - zi;
      const double w = fmax(0.0, 1 - (dx * dx + dy * dy + dz * dz) * inv_h2);  // W_smooth (Eq. 3)
      m[0] += w;
      m[1] += (mass ? mass[k] : 0.0) * w;
      m[2] += w * dx;
      m[3] += w * dy;
      m[4] += w * dz;
      m[5] += w * dx * dx;
      m[6] += w * dy * dy;
      m[7] += w * dz * dz;
      m[8] += w * dx * dy;
      m[9] += w * dx * dz;
      m[10] += w * dy * dz;
    }
  });
  for (int q = 0; q < 11; ++q) moments[11 * static_cast<size_t>(i) + q] = m[q];
  double r = 1;
  if (m[0] > 0) {
    const double mean[3] = {m[2] / m[0], m[3] / m[0], m[4] / m[0]};
    const double c[6] = {m[5] / m[0] - mean[0] * mean[0], m[6] / m[0] - mean[1] * mean[1],
                         m[7] / m[0] - mean[2] * mean[2], m[8] / m[0] - mean[0] * mean[1],
                         m[9] / m[0] - mean[0] * mean[2], m[10] / m[0] - mean[1] * mean[2]};
    double lo, hi;
    extreme_eigenvalues(c, lo, hi);
    r = hi > 0 ? fmax(0.0, lo) / hi : 1.0;  // a lone particle is not a sheet
  }
  ratio[i] = r;
}

/// Milliseconds of what `launch` enqueues, by CUDA events.
template <class F>
double timed(F&& launch) {
  cudaEvent_t a, b;
  check(cudaEventCreate(&a), "cudaEventCreate");
  check(cudaEventCreate(&b), "cudaEventCreate");
  check(cudaEventRecord(a), "cudaEventRecord");
  launch();
  check(cudaGetLastError(), "kernel launch");
  check(cudaEventRecord(b), "cudaEventRecord");
  check(cudaEventSynchronize(b), "kernel");
  float ms = 0;
  check(cudaEventElapsedTime(&ms, a, b), "cudaEventElapsedTime");
  cudaEventDestroy(a);
  cudaEventDestroy(b);
  return ms;
}

constexpr int kBlock = 256;
unsigned blocks(size_t n) {
  return static_cast<unsigned>((n + kBlock - 1) / kBlock);
}

}  // namespace

bool built() {
  return true;
}

DeviceInfo probe() {
  DeviceInfo info;
  int count = 0;
  const cudaError_t e = cudaGetDeviceCount(&count);
  if (e != cudaSuccess) {
    info.why = std::string("no CUDA device (") + cudaGetErrorString(e) + ")";
    return info;
  }
  if (count == 0) {
    info.why = "no CUDA device";
    return info;
  }
  cudaDeviceProp p{};
  if (cudaGetDeviceProperties(&p, 0) != cudaSuccess) {
    info.why = "cudaGetDeviceProperties failed";
    return info;
  }
  info.present = true;
  info.name = p.name;
  info.major = p.major;
  info.minor = p.minor;
  info.multiprocessors = p.multiProcessorCount;
  info.memory_gib = static_cast<double>(p.totalGlobalMem) / (1024.0 * 1024.0 * 1024.0);
  int clock_khz = 0, bus_bits = 0;
  if (cudaDeviceGetAttribute(&clock_khz, cudaDevAttrMemoryClockRate, 0) == cudaSuccess &&
      cudaDeviceGetAttribute(&bus_bits, cudaDevAttrGlobalMemoryBusWidth, 0) == cudaSuccess)
    info.peak_gbs = 2.0 * clock_khz * 1e3 * (bus_bits / 8.0) / 1e9;
  return info;
}

struct Resident::Impl {
  size_t np = 0;
  Buffer<double> x, v, m, mid;
  Layout faces[3];
  Buffer<double> u[3], uo[3], mom[3], w[3];
  Layout cells;
  Buffer<double> diag, sx, sy;
  Buffer<float> c[3];
  Buckets host_buckets;
  Buffer<unsigned> start, index;
  Buffer<double> bx[3], bmass, out, out2;

  Grid grid() const {
    Grid g{};
    g.cell = host_buckets.cell;
    for (int a = 0; a < 3; ++a) {
      g.lo[a] = host_buckets.lo[a];
      g.n[a] = host_buckets.n[a];
      g.x[a] = bx[a].p;
    }
    g.start = start.p;
    g.index = index.p;
    return g;
  }

  Buffer<double>& face(Face which, int a) {
    switch (which) {
      case Face::U:
        return u[a];
      case Face::UOld:
        return uo[a];
      case Face::Momentum:
        return mom[a];
      default:
        return w[a];
    }
  }
  Faces view() const {
    Faces f{};
    for (int a = 0; a < 3; ++a) {
      f.l[a] = lat(faces[a]);
      f.u[a] = u[a].p;
      f.uo[a] = uo[a].p;
    }
    return f;
  }
};

Resident::Resident() : impl_(std::make_unique<Impl>()) {
  const DeviceInfo d = probe();
  if (!d.present) throw std::runtime_error(d.why);
  check(cudaSetDevice(0), "cudaSetDevice");
}

Resident::~Resident() = default;

void Resident::set_particles(size_t n, const double* position, const double* velocity, const double* mass) {
  impl_->np = n;
  impl_->x.upload(position, 3 * n);
  impl_->v.upload(velocity, 3 * n);
  impl_->m.upload(mass, n);
}

void Resident::get_particles(double* position, double* velocity) const {
  if (position) impl_->x.download(position);
  if (velocity) impl_->v.download(velocity);
}

size_t Resident::particles() const {
  return impl_->np;
}

void Resident::set_faces(const Layout layout[3]) {
  for (int a = 0; a < 3; ++a) {
    impl_->faces[a] = layout[a];
    const size_t s = layout[a].size();
    for (Buffer<double>* b : {&impl_->u[a], &impl_->uo[a], &impl_->mom[a], &impl_->w[a]}) {
      b->resize(s);
      check(cudaMemset(b->p, 0, s * sizeof(double)), "cudaMemset");
    }
  }
}

void Resident::set_face(Face which, int axis, const double* values) {
  Buffer<double>& b = impl_->face(which, axis);
  b.upload(values, impl_->faces[axis].size());
}

void Resident::get_face(Face which, int axis, double* values) const {
  impl_->face(which, axis).download(values);
}

double Resident::p2g(int axis, const P2G& kernel, double dx) {
  Impl& s = *impl_;
  const Lat l = lat(s.faces[axis]);
  const size_t cells = s.faces[axis].size();
  return timed([&] {
    cudaMemsetAsync(s.mom[axis].p, 0, cells * sizeof(double));
    cudaMemsetAsync(s.w[axis].p, 0, cells * sizeof(double));
    if (s.np == 0) return;
    if (kernel.sharp)
      p2g_sharp<<<blocks(s.np), kBlock>>>(s.np, s.x.p, s.v.p, s.m.p, axis, dx, kernel.h, kernel.clamp, l, s.mom[axis].p,
                                          s.w[axis].p);
    else
      p2g_trilinear<<<blocks(s.np), kBlock>>>(s.np, s.x.p, s.v.p, s.m.p, axis, 1.0 / dx, l, s.mom[axis].p, s.w[axis].p);
  });
}

double Resident::g2p(double flip, double dx) {
  Impl& s = *impl_;
  const Faces f = s.view();
  return timed([&] {
    if (s.np) g2p_blend<<<blocks(s.np), kBlock>>>(s.np, s.x.p, s.v.p, f, flip, 1.0 / dx);
  });
}

double Resident::advect(double dt, double dx, bool keep_midpoints) {
  Impl& s = *impl_;
  const Faces f = s.view();
  if (keep_midpoints) s.mid.resize(3 * s.np);
  double* mid = keep_midpoints ? s.mid.p : nullptr;
  return timed([&] {
    if (s.np) advect_rk2<<<blocks(s.np), kBlock>>>(s.np, s.x.p, mid, f, dt, 1.0 / dx);
  });
}

void Resident::get_midpoints(double* midpoints) const {
  impl_->mid.download(midpoints);
}

void Resident::set_operator(const Layout& cells, const double* diag, const float* const coupling[3]) {
  Impl& s = *impl_;
  s.cells = cells;
  s.diag.upload(diag, cells.size());
  for (int a = 0; a < 3; ++a) s.c[a].upload(coupling[a], cells.size());
  s.sx.resize(cells.size());
  s.sy.resize(cells.size());
}

double Resident::apply(const double* x, double* y) {
  Impl& s = *impl_;
  s.sx.upload(x, s.cells.size());
  const Lat l = lat(s.cells);
  const double ms = timed(
      [&] { stencil<<<blocks(s.cells.size()), kBlock>>>(l, s.diag.p, s.c[0].p, s.c[1].p, s.c[2].p, s.sx.p, s.sy.p); });
  s.sy.download(y);
  return ms;
}

void Resident::set_buckets(const Buckets& b, const double* slot_mass) {
  Impl& s = *impl_;
  s.host_buckets = b;
  const size_t nb = static_cast<size_t>(b.n[0]) * b.n[1] * b.n[2] + 1;
  s.start.upload(b.start, b.points ? nb : 0);
  s.index.upload(b.index, b.points);
  for (int a = 0; a < 3; ++a) s.bx[a].upload(b.x[a], b.points);
  if (slot_mass)
    s.bmass.upload(slot_mass, b.points);
  else
    s.bmass.resize(0);
}

double Resident::ghost_density(size_t own, double radius, double* rho) {
  Impl& s = *impl_;
  s.out.resize(own);
  const size_t pts = s.host_buckets.points;
  const Grid g = s.grid();
  const double ms = timed([&] {
    if (pts) ghost_density_kernel<<<blocks(pts), kBlock>>>(g, pts, own, radius, s.out.p);
  });
  s.out.download(rho);
  return ms;
}

double Resident::sheet_moments(size_t own, double h, double* moments, double* ratio) {
  Impl& s = *impl_;
  s.out.resize(11 * own);
  s.out2.resize(own);
  const size_t pts = s.host_buckets.points;
  const Grid g = s.grid();
  const double* mass = s.bmass.n ? s.bmass.p : nullptr;
  const double ms = timed([&] {
    if (pts) sheet_moments_kernel<<<blocks(pts), kBlock>>>(g, mass, pts, own, h, s.out.p, s.out2.p);
  });
  s.out.download(moments);
  s.out2.download(ratio);
  return ms;
}

}  // namespace ghostflip::gpu
