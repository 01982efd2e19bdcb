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

}  // namespace ghostflip::gpu
