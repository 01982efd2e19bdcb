// Every kernel of the CUDA path (src/gpu/gpu.hpp) against its CPU reference
// (transfer/kernels.hpp, and the pressure stencil's definition) on generated
// particles, with the timings of both: a self-contained program (static CUDA
// runtime and C++ library, no MPI, no PETSc) to carry to a machine with a GPU.
//   gpu_kernels [--sizes 1,8] [--repeat 5] [--cpu-only]
// sizes: millions of particles (2^20 each), 8 per cell in a block of the box.
// Exit 0: every check within its bound; 1: a check failed; 77: no CUDA
// device (ctest's SKIP_RETURN_CODE), with the reason. --cpu-only runs the
// references and the bounds' bookkeeping alone (what this machine can do).
#include <sys/random.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "src/ghost_mass/density.hpp"
#include "src/gpu/gpu.hpp"
#include "src/grid/mac.hpp"
#include "src/particles/neighbour_grid.hpp"
#include "src/particles/particles.hpp"
#include "src/sheets/moments.hpp"
#include "src/transfer/kernels.hpp"

// The C++ library linked into this program asks for arc4random (glibc
// 2.36) for std::random_device, which the program never uses; defined here
// on getrandom (glibc 2.25), the program needs glibc 2.34 at most (Ubuntu
// 22.04, RHEL 9), where a GPU machine may stand.
extern "C" std::uint32_t arc4random() noexcept {
  std::uint32_t v = 0;
  while (getrandom(&v, sizeof v, 0) != static_cast<ssize_t>(sizeof v)) {
  }
  return v;
}

namespace {

using ghostflip::core::Box3i;
using ghostflip::core::Vec3;
using ghostflip::grid::Field;
using ghostflip::grid::MacField;
using ghostflip::grid::Stagger;
using ghostflip::particles::NeighbourGrid;
using ghostflip::particles::Particles;
namespace gpu = ghostflip::gpu;
namespace transfer = ghostflip::transfer;

constexpr double kU = 0x1p-53;  // unit roundoff of double

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

/// A deterministic generator (so a failure can be rerun).
struct Lcg {
  std::uint64_t s;
  double next() {  // in [0, 1)
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(s >> 11) * 0x1p-53;
  }
};

struct Case {
  int block[3];    // liquid cells, 8 particles each
  int margin = 4;  // box cells around the block on every side
  double dx = 1.0 / 64;
  Box3i cells;  // the rank's ghosted cell box, from 0
  Particles p;
  std::vector<double> mass;  // P2G's factor: m0 x [0.5, 2] (as the ghost mass ranges)
  MacField u, u_old;
};

Box3i face_box(const Box3i& cells, int a) {
  Box3i b = cells;
  b.hi[a] += 1;
  return b;
}

Field face_field(const Box3i& cells, int a) {
  const Stagger s = a == 0 ? Stagger::FaceX : (a == 1 ? Stagger::FaceY : Stagger::FaceZ);
  const Box3i b = face_box(cells, a);
  return Field(s, b, b, 0.0);
}

gpu::Layout layout_of(const Field& f) {
  gpu::Layout l;
  for (int a = 0; a < 3; ++a) {
    l.lo[a] = f.ghosted().lo[a];
    l.n[a] = f.ghosted().extent(a);
    l.offset[a] = ghostflip::grid::sample_offset(f.stagger(), a);
  }
  return l;
}

/// A smooth velocity field of about 1 m/s, and u_old a little off it.
double velocity(int a, double x, double y, double z, double phase) {
  const double k = 2 * M_PI;
  switch (a) {
    case 0:
      return std::sin(k * y + phase) * std::cos(k * z);
    case 1:
      return std::sin(k * z + phase) * std::cos(k * x) - 0.3;
    default:
      return std::sin(k * x + phase) * std::cos(k * y);
  }
}

void build(Case& c, std::uint64_t seed) {
  for (int a = 0; a < 3; ++a) {
    c.cells.lo[a] = 0;
    c.cells.hi[a] = c.block[a] + 2 * c.margin;
  }
  const long long n = 8LL * c.block[0] * c.block[1] * c.block[2];
  c.p.reserve(static_cast<size_t>(n));
  c.mass.reserve(static_cast<size_t>(n));
  Lcg r{seed};
  const double d0 = c.dx / 2, m0 = 1000 * d0 * d0 * d0;
  std::int64_t id = 0;
  for (int k = 0; k < 2 * c.block[2]; ++k)
    for (int j = 0; j < 2 * c.block[1]; ++j)
      for (int i = 0; i < 2 * c.block[0]; ++i) {
        Vec3 x;
        const int q[3] = {i, j, k};
        for (int a = 0; a < 3; ++a) x[a] = (c.margin + (q[a] + 0.5) / 2) * c.dx + (r.next() - 0.5) * 0.2 * d0;
        Vec3 v{velocity(0, x[0], x[1], x[2], 0), velocity(1, x[0], x[1], x[2], 0), velocity(2, x[0], x[1], x[2], 0)};
        for (int a = 0; a < 3; ++a) v[a] += 0.05 * (r.next() - 0.5);
        c.p.push_back(x, v, m0, id++);
        c.mass.push_back(m0 * (0.5 + 1.5 * r.next()));
      }
  for (int a = 0; a < 3; ++a) {
    c.u[a] = face_field(c.cells, a);
    c.u_old[a] = face_field(c.cells, a);
    const Box3i b = face_box(c.cells, a);
    for (int k = b.lo[2]; k < b.hi[2]; ++k)
      for (int j = b.lo[1]; j < b.hi[1]; ++j)
        for (int i = b.lo[0]; i < b.hi[0]; ++i) {
          const double o[3] = {a == 0 ? 0.0 : 0.5, a == 1 ? 0.0 : 0.5, a == 2 ? 0.0 : 0.5};
          const double x = (i + o[0]) * c.dx, y = (j + o[1]) * c.dx, z = (k + o[2]) * c.dx;
          c.u[a](i, j, k) = velocity(a, x, y, z, 0.0);
          c.u_old[a](i, j, k) = velocity(a, x, y, z, 0.1);
        }
  }
}

struct Checks {
  int failed = 0, passed = 0;
  void check(bool ok, const std::string& what) {
    std::printf("%s %s\n", ok ? "ok  " : "FAIL", what.c_str());
    (ok ? passed : failed)++;
  }
};

/// Largest |a - b| / bound over n values (bound > 0), and how many were equal.
struct Compare {
  double worst = 0;  // max |a - b| / bound
  double max_abs = 0;
  size_t exact = 0, n = 0;
  void add(double a, double b, double bound) {
    const double d = std::abs(a - b);
    max_abs = std::max(max_abs, d);
    exact += d == 0;
    ++n;
    if (d > 0) worst = std::max(worst, bound > 0 ? d / bound : HUGE_VAL);
  }
  std::string text() const {
    char b[160];
    std::snprintf(b, sizeof b, "max |gpu - cpu| %.3g (%.3g of the bound), %zu of %zu exact", max_abs, worst, exact, n);
    return b;
  }
};

gpu::Buckets buckets_of(const NeighbourGrid& g) {
  gpu::Buckets b;
  b.cell = g.cell();
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = g.origin(a);
    b.n[a] = g.extent(a);
    b.x[a] = g.coordinate(a);
  }
  b.start = g.starts();
  b.index = g.indices();
  b.points = g.size();
  return b;
}

/// The host <-> device copies a phase-by-phase port would make per substep.
struct Transfer {
  size_t particles = 0;
  double bytes = 0, ms = 0;
  std::vector<double> samples;
};

struct Row {
  std::string kernel;
  size_t particles = 0;
  double cpu_ms = 0, gpu_ms = 0, bytes = 0;
};

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> sizes{1, 8};
  int repeat = 5;
  bool cpu_only = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--sizes" && i + 1 < argc) {
      sizes.clear();
      for (const char* s = argv[++i]; *s;) {
        sizes.push_back(std::atoi(s));
        while (*s && *s != ',') ++s;
        if (*s == ',') ++s;
      }
    } else if (a == "--repeat" && i + 1 < argc) {
      repeat = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--cpu-only") {
      cpu_only = true;
    } else {
      std::fprintf(stderr, "gpu_kernels: unknown argument '%s' (--sizes 1,8 --repeat 5 --cpu-only)\n", a.c_str());
      return 2;
    }
  }
  for (int s : sizes)
    if (s != 1 && s != 2 && s != 4 && s != 8 && s != 16) {
      std::fprintf(stderr, "gpu_kernels: --sizes takes 1, 2, 4, 8 or 16 (millions of particles), got %d\n", s);
      return 2;
    }
  const gpu::DeviceInfo dev = gpu::probe();
  if (!dev.present && !cpu_only) {
    std::printf("SKIP: %s; the CUDA kernels were compiled (this build has the CUDA path: %s) but cannot run here\n",
                dev.why.c_str(), gpu::built() ? "yes" : "no");
    return 77;
  }
  if (dev.present)
    std::printf("device: %s, compute %d.%d, %d SMs, %.1f GiB, peak %.0f GB/s\n", dev.name.c_str(), dev.major, dev.minor,
                dev.multiprocessors, dev.memory_gib, dev.peak_gbs);
  Checks c;
  std::vector<Row> rows;
  std::vector<Transfer> transfers;
  for (int size : sizes) {
    Case cs;
    // 2^17 cells per million (2^20) particles: 64 x 64 x 32, then doubled along z, y, x.
    cs.block[0] = 64;
    cs.block[1] = 64;
    cs.block[2] = 32;
    for (int s = size, axis = 2; s > 1; s /= 2, axis = (axis + 2) % 3) cs.block[axis] *= 2;
    const double t0 = now();
    build(cs, 12345u + size);
    const size_t np = cs.p.size();
    std::printf("\n%zu particles, block %d x %d x %d cells, box %d x %d x %d (set-up %.1f s)\n", np, cs.block[0],
                cs.block[1], cs.block[2], cs.cells.extent(0), cs.cells.extent(1), cs.cells.extent(2), now() - t0);
    const double dx = cs.dx, inv_dx = 1 / dx;
    std::unique_ptr<gpu::Resident> g;
    gpu::Layout lay[3];
    for (int a = 0; a < 3; ++a) lay[a] = layout_of(cs.u[a]);
    if (!cpu_only) {
      g = std::make_unique<gpu::Resident>();
      g->set_particles(np, &cs.p.position[0].x, &cs.p.velocity[0].x, cs.mass.data());
      g->set_faces(lay);
      for (int a = 0; a < 3; ++a) {
        g->set_face(gpu::Resident::Face::U, a, cs.u[a].data());
        g->set_face(gpu::Resident::Face::UOld, a, cs.u_old[a].data());
      }
    }

    // P2G, both kernels, every axis. Bound per face: the two sums of the same
    // K terms in different orders each err by at most (K - 1) u sum|t|
    // (Higham's bound, to first order), and the CPU's edge path forms a
    // term's weight in another order (2 u |t| more): (2 K + 4) u sum|t|.
    for (bool sharp : {false, true}) {
      transfer::P2GKernel k;
      k.kind = sharp ? transfer::Kernel::Sharp : transfer::Kernel::Trilinear;
      k.h = 1.0 * dx;  // alpha5 d0 with alpha5 = 2 at 8 per cell: reaches 3 samples a side
      gpu::P2G gk{sharp, k.h, k.clamp};
      Row row{sharp ? "P2G W_sharp (3 axes)" : "P2G trilinear (3 axes)", np, 0, 0, 0};
      Compare mom_cmp, w_cmp;
      for (int a = 0; a < 3; ++a) {
        Field mom = face_field(cs.cells, a), w = face_field(cs.cells, a);
        std::vector<double> cpu_t;
        for (int r = 0; r < 1; ++r) {  // one CPU pass: the reference's time, once
          mom.fill(0);
          w.fill(0);
          const double s = now();
          if (sharp)
            transfer::deposit_sharp(cs.p, 0, np, cs.mass, a, dx, k, mom, w);
          else
            transfer::deposit_trilinear(cs.p, 0, np, cs.mass, a, inv_dx, mom, w);
          cpu_t.push_back((now() - s) * 1e3);
        }
        row.cpu_ms += median(cpu_t);
        // sum |t| and K per face: the deposit of |u| and of a unit count.
        Field abs_mom = face_field(cs.cells, a), abs_w = face_field(cs.cells, a);
        Field count = face_field(cs.cells, a), unit = face_field(cs.cells, a);
        {
          Particles q = cs.p;
          for (auto& v : q.velocity)
            for (int b = 0; b < 3; ++b) v[b] = std::abs(v[b]);
          if (sharp)
            transfer::deposit_sharp(q, 0, np, cs.mass, a, dx, k, abs_mom, abs_w);
          else
            transfer::deposit_trilinear(q, 0, np, cs.mass, a, inv_dx, abs_mom, abs_w);
          // K: with unit mass and a huge clamp every sample's weight is 1
          // (W_sharp = 1/clamp^2 - 1 > 0 inside h) or, for the hat, counted
          // from the eight samples the particle touches in the box.
          const Box3i b = face_box(cs.cells, a);
          for (size_t n = 0; n < np; ++n) {
            double gx[3];
            for (int e = 0; e < 3; ++e)
              gx[e] = cs.p.position[n][e] * inv_dx - ghostflip::grid::sample_offset(count.stagger(), e);
            int lo[3], hi[3];
            for (int e = 0; e < 3; ++e) {
              if (sharp) {
                lo[e] = std::max(b.lo[e], static_cast<int>(std::ceil(gx[e] - k.h * inv_dx)));
                hi[e] = std::min(b.hi[e] - 1, ghostflip::core::floor_int(gx[e] + k.h * inv_dx));
              } else {
                lo[e] = std::max(b.lo[e], ghostflip::core::floor_int(gx[e]));
                hi[e] = std::min(b.hi[e] - 1, ghostflip::core::floor_int(gx[e]) + 1);
              }
            }
            for (int kk = lo[2]; kk <= hi[2]; ++kk)
              for (int j = lo[1]; j <= hi[1]; ++j)
                for (int i = lo[0]; i <= hi[0]; ++i) count(i, j, kk) += 1;
          }
        }
        {
          std::vector<double> gm(mom.size()), gw(w.size());
          if (!cpu_only) {
            std::vector<double> gt;
            for (int r = 0; r < repeat; ++r) gt.push_back(g->p2g(a, gk, dx));
            row.gpu_ms += median(gt);
            g->get_face(gpu::Resident::Face::Momentum, a, gm.data());
            g->get_face(gpu::Resident::Face::Weight, a, gw.data());
          } else {
            // The bounds checked without a device: the same deposit with
            // the particles in reverse order, another order of every sum.
            Particles rev;
            rev.reserve(np);
            std::vector<double> rmass(np);
            for (size_t n = 0; n < np; ++n) {
              rev.push_back(cs.p.position[np - 1 - n], cs.p.velocity[np - 1 - n], 0, 0);
              rmass[n] = cs.mass[np - 1 - n];
            }
            Field rm = face_field(cs.cells, a), rw = face_field(cs.cells, a);
            if (sharp)
              transfer::deposit_sharp(rev, 0, np, rmass, a, dx, k, rm, rw);
            else
              transfer::deposit_trilinear(rev, 0, np, rmass, a, inv_dx, rm, rw);
            std::copy(rm.data(), rm.data() + rm.size(), gm.begin());
            std::copy(rw.data(), rw.data() + rw.size(), gw.begin());
          }
          for (size_t q = 0; q < mom.size(); ++q) {
            const double K = count.data()[q];
            mom_cmp.add(gm[q], mom.data()[q], (2 * K + 4) * kU * abs_mom.data()[q]);
            w_cmp.add(gw[q], w.data()[q], (2 * K + 4) * kU * abs_w.data()[q]);
          }
        }
        // Compulsory traffic: each particle's position, one velocity
        // component and its mass read once, the two sums written once.
        row.bytes += np * 40.0 + 2 * 8.0 * mom.size();
      }
      const std::string against = cpu_only ? " (reversed order on the CPU)" : "";
      c.check(mom_cmp.worst <= 1, row.kernel + ", sum m u W" + against + ": " + mom_cmp.text());
      c.check(w_cmp.worst <= 1, row.kernel + ", sum m W" + against + ": " + w_cmp.text());
      if (cpu_only)
        c.check(mom_cmp.exact < mom_cmp.n,
                row.kernel + ": the reversed order changes some sums (the bound is exercised)");
      rows.push_back(row);
    }

    // G2P and advection: the same IEEE operations in the same order on both
    // (FMA contraction off on the device, none on this CPU build): exact;
    // the bound allows each of the about 20 roundings of a value to differ
    // by one unit, 32 u (|v| + 3 max|u|), in case a compiler fuses one.
    {
      double umax = 0;
      for (int a = 0; a < 3; ++a)
        for (size_t q = 0; q < cs.u[a].size(); ++q)
          umax = std::max({umax, std::abs(cs.u[a].data()[q]), std::abs(cs.u_old[a].data()[q])});
      Particles q = cs.p;
      const double flip = 0.95;
      std::vector<double> cpu_t;
      for (int r = 0; r < 1; ++r) {  // one CPU pass: the reference's time, once
        q.velocity = cs.p.velocity;
        const double s = now();
        transfer::grid_to_particles(q, cs.u, cs.u_old, flip, dx);
        cpu_t.push_back((now() - s) * 1e3);
      }
      Row row{"G2P FLIP/PIC", np, median(cpu_t), 0, np * 72.0 + 48.0 * cs.u[0].size()};
      if (!cpu_only) {
        std::vector<double> gt;
        for (int r = 0; r < repeat; ++r) {
          g->set_particles(np, &cs.p.position[0].x, &cs.p.velocity[0].x, cs.mass.data());
          gt.push_back(g->g2p(flip, dx));
        }
        row.gpu_ms = median(gt);
        std::vector<double> v(3 * np);
        g->get_particles(nullptr, v.data());
        Compare cmp;
        for (size_t n = 0; n < np; ++n)
          for (int a = 0; a < 3; ++a)
            cmp.add(v[3 * n + a], q.velocity[n][a], 32 * kU * (std::abs(cs.p.velocity[n][a]) + 3 * umax));
        c.check(cmp.worst <= 1, "G2P: " + cmp.text());
      }
      rows.push_back(row);

      const double dt = 0.8 * dx / umax;  // cfl 0.8
      std::vector<Vec3> mid(np), end(np);
      cpu_t.clear();
      for (int r = 0; r < 1; ++r) {  // one CPU pass: the reference's time, once
        const double s = now();
        for (size_t n = 0; n < np; ++n) transfer::rk2_midpoint(cs.u, cs.p.position[n], dt, inv_dx, mid[n], end[n]);
        cpu_t.push_back((now() - s) * 1e3);
      }
      Row adv{"advection RK2", np, median(cpu_t), 0, np * 48.0 + 24.0 * cs.u[0].size()};
      if (!cpu_only) {
        std::vector<double> gt;
        for (int r = 0; r < repeat; ++r) {
          g->set_particles(np, &cs.p.position[0].x, &cs.p.velocity[0].x, cs.mass.data());
          gt.push_back(g->advect(dt, dx, r + 1 == repeat));
        }
        adv.gpu_ms = median(gt);
        std::vector<double> x(3 * np), xm(3 * np);
        g->get_particles(x.data(), nullptr);
        g->get_midpoints(xm.data());
        Compare cmp;
        for (size_t n = 0; n < np; ++n)
          for (int a = 0; a < 3; ++a) {
            const double b = 32 * kU * (std::abs(cs.p.position[n][a]) + dt * 3 * umax);
            cmp.add(xm[3 * n + a], mid[n][a], b);
            cmp.add(x[3 * n + a], end[n][a], b);
          }
        c.check(cmp.worst <= 1, "advection (midpoints and ends): " + cmp.text());
      }
      rows.push_back(adv);

      // What porting the phases one by one would move each substep, the
      // CPU work between them staying (docs/gpu.md, "What remains"): the
      // particles up before P2G, the two sums down after it, u and u_old up
      // before G2P, the velocities and positions down after the advection.
      if (!cpu_only) {
        Transfer t;
        t.particles = np;
        const size_t faces = cs.u[0].size() + cs.u[1].size() + cs.u[2].size();
        std::vector<double> x(3 * np), v(3 * np), f(cs.u[0].size());
        t.bytes = 56.0 * np + 48.0 * np + 8.0 * 4 * faces;
        for (int r = 0; r < repeat; ++r) {
          const double s = now();
          g->set_particles(np, &cs.p.position[0].x, &cs.p.velocity[0].x, cs.mass.data());
          for (int a = 0; a < 3; ++a) {
            f.resize(cs.u[a].size());
            g->get_face(gpu::Resident::Face::Momentum, a, f.data());
            g->get_face(gpu::Resident::Face::Weight, a, f.data());
            g->set_face(gpu::Resident::Face::U, a, cs.u[a].data());
            g->set_face(gpu::Resident::Face::UOld, a, cs.u_old[a].data());
          }
          g->get_particles(x.data(), v.data());
          t.samples.push_back((now() - s) * 1e3);
        }
        t.ms = median(t.samples);
        transfers.push_back(t);
      }
    }

    // The pressure operator on the cells: the block's cells unknown (diag 6
    // with a ghost-fluid surplus at the top), couplings the face weights in
    // (0, 1] between two unknowns. Exact as above; bound 16 u (|d x| +
    // sum |c x_nb|) for one fused rounding per term.
    {
      const Box3i& b = cs.cells;
      Field d(Stagger::Cell, b, b, 0.0), x(Stagger::Cell, b, b, 0.0), y(Stagger::Cell, b, b, 0.0),
          mag(Stagger::Cell, b, b, 0.0);
      std::array<ghostflip::grid::BasicField<float>, 3> cf;
      for (auto& f : cf) f = ghostflip::grid::BasicField<float>(Stagger::Cell, b, b, 0.0f);
      Lcg r{777u + size};
      auto unknown = [&](int i, int j, int k) {
        return i >= cs.margin && i < cs.margin + cs.block[0] && j >= cs.margin && j < cs.margin + cs.block[1] &&
               k >= cs.margin && k < cs.margin + cs.block[2];
      };
      for (int k = b.lo[2]; k < b.hi[2]; ++k)
        for (int j = b.lo[1]; j < b.hi[1]; ++j)
          for (int i = b.lo[0]; i < b.hi[0]; ++i) {
            x(i, j, k) = unknown(i, j, k) ? r.next() - 0.5 : 0.0;
            if (!unknown(i, j, k)) continue;
            d(i, j, k) = 6 + (j + 1 == cs.margin + cs.block[1] ? 1 / (0.01 + r.next()) : 0.0);
            const int q[3] = {i, j, k};
            for (int a = 0; a < 3; ++a) {
              int lo[3] = {q[0], q[1], q[2]};
              lo[a] -= 1;
              if (unknown(lo[0], lo[1], lo[2])) cf[a](i, j, k) = static_cast<float>(0.25 + 0.75 * r.next());
            }
          }
      auto reference = [&]() {
        const long long sy = d.stride(1), sz = d.stride(2);
        for (int k = b.lo[2]; k < b.hi[2]; ++k)
          for (int j = b.lo[1]; j < b.hi[1]; ++j)
            for (int i = b.lo[0]; i < b.hi[0]; ++i) {
              const long long n = d.at(i, j, k);
              const bool edge = i == b.lo[0] || j == b.lo[1] || k == b.lo[2] || i + 1 == b.hi[0] || j + 1 == b.hi[1] ||
                                k + 1 == b.hi[2];
              if (edge || d.data()[n] == 0) {
                y.data()[n] = 0;
                continue;
              }
              const double* xx = x.data();
              double s = static_cast<double>(cf[0].data()[n]) * xx[n - 1];
              s += static_cast<double>(cf[0].data()[n + 1]) * xx[n + 1];
              s += static_cast<double>(cf[1].data()[n]) * xx[n - sy];
              s += static_cast<double>(cf[1].data()[n + sy]) * xx[n + sy];
              s += static_cast<double>(cf[2].data()[n]) * xx[n - sz];
              s += static_cast<double>(cf[2].data()[n + sz]) * xx[n + sz];
              y.data()[n] = d.data()[n] * xx[n] - s;
              mag.data()[n] = std::abs(d.data()[n] * xx[n]) + std::abs(cf[0].data()[n] * xx[n - 1]) +
                              std::abs(cf[0].data()[n + 1] * xx[n + 1]) + std::abs(cf[1].data()[n] * xx[n - sy]) +
                              std::abs(cf[1].data()[n + sy] * xx[n + sy]) + std::abs(cf[2].data()[n] * xx[n - sz]) +
                              std::abs(cf[2].data()[n + sz] * xx[n + sz]);
            }
      };
      std::vector<double> cpu_t;
      for (int rr = 0; rr < 1; ++rr) {
        const double s = now();
        reference();
        cpu_t.push_back((now() - s) * 1e3);
      }
      Row row{"pressure operator (7-point)", np, median(cpu_t), 0, 36.0 * d.size()};
      if (!cpu_only) {
        gpu::Layout cl;
        for (int a = 0; a < 3; ++a) {
          cl.lo[a] = b.lo[a];
          cl.n[a] = b.extent(a);
        }
        const float* cp[3] = {cf[0].data(), cf[1].data(), cf[2].data()};
        g->set_operator(cl, d.data(), cp);
        std::vector<double> gy(d.size()), gt;
        for (int rr = 0; rr < repeat; ++rr) gt.push_back(g->apply(x.data(), gy.data()));
        row.gpu_ms = median(gt);
        Compare cmp;
        for (size_t n = 0; n < d.size(); ++n) cmp.add(gy[n], y.data()[n], 16 * kU * mag.data()[n]);
        c.check(cmp.worst <= 1, "pressure operator: " + cmp.text());
      }
      rows.push_back(row);
    }

    if (cpu_only) continue;  // the neighbour sums check nothing without a device
    std::vector<const Vec3*> pts;
    pts.reserve(np);
    for (const Vec3& x : cs.p.position) pts.push_back(&x);
    const double d0 = dx / 2;

    // Eq. 15: the ghost density of radius alpha5 d0 (alpha5 = 2 here) on the
    // stage's buckets two radii wide. Each term is rounded to a multiple of
    // 2^-50 from w = 1 - r^2/h^2, whose roundings (6, each at most u of a
    // value <= 3) differ by at most 8 u < 2^-50 between two compilations
    // (the CPU's AVX2 clone fuses multiply-adds): a term differs by at most
    // one unit, and rho by K 2^-50 for K terms near or inside the radius;
    // with the same roundings on both, not at all.
    {
      const double radius = 2 * d0;
      const NeighbourGrid grid(pts, 2 * radius);
      std::vector<double> rho(np);
      std::vector<double> cpu_t;
      for (int r = 0; r < 1; ++r) {  // one CPU pass: the reference's time, once
        const double s = now();
        ghostflip::ghost_mass::ghost_densities(grid, np, radius, rho);
        cpu_t.push_back((now() - s) * 1e3);
      }
      Row row{"ghost density (Eq. 15)", np, median(cpu_t), 0, 0};
      std::vector<double> K(np, 0);
      double terms = 0;
      for (size_t n = 0; n < np; ++n) {
        grid.query(cs.p.position[n], radius * (1 + 1e-6), [&](unsigned, double) { K[n] += 1; });
        grid.runs_near(cs.p.position[n], radius, [&](unsigned s0, unsigned s1) { terms += s1 - s0; });
      }
      row.bytes = 24.0 * np + 24.0 * terms;  // each point once, each visited neighbour's position
      if (!cpu_only) {
        g->set_buckets(buckets_of(grid));
        std::vector<double> gr(np), gt;
        for (int r = 0; r < repeat; ++r) gt.push_back(g->ghost_density(np, radius, gr.data()));
        row.gpu_ms = median(gt);
        Compare cmp;
        for (size_t n = 0; n < np; ++n) cmp.add(gr[n], rho[n], K[n] * 0x1p-50);
        c.check(cmp.worst <= 1, "ghost density: " + cmp.text());
      }
      rows.push_back(row);
    }

    // Eq. 1-4 and Eq. 11: the sheet stage's sums under W_smooth of radius
    // alpha1 d0 (alpha1 = 4, Table 1) on its half-kernel buckets, the
    // covariance and sigma3/sigma1. Sums: both orders err by at most K u
    // sum|t| each, and a term's own roundings by at most 8 u |t| where one
    // side fuses: (2 K + 16) u sum|t|. The ratio: near equal eigenvalues
    // (the bulk) the closed form takes the root of its discriminant, which
    // turns the inputs' relative error e into sqrt(e) of sigma1; with e
    // below 1e-13 here, 64 sqrt(u) = 6.7e-7 bounds it, and the thin flag
    // (ratio < alpha2 = 0.2) agrees wherever the CPU's ratio is further than
    // that from alpha2.
    {
      const double h = 4 * d0, inv_h2 = 1 / (h * h);
      const NeighbourGrid grid(pts, h / 2);
      const size_t slots = grid.size();
      std::vector<double> smass(slots);
      for (unsigned s = 0; s < slots; ++s) smass[s] = cs.mass[grid.index(s)];
      const double *X = grid.coordinate(0), *Y = grid.coordinate(1), *Z = grid.coordinate(2);
      std::vector<ghostflip::sheets::Moments> mo(np);
      std::vector<double> ratio(np);
      std::vector<double> cpu_t;
      for (int r = 0; r < 1; ++r) {  // one CPU pass: the reference's time, once
        const double s = now();
        for (unsigned q = 0; q < slots; ++q) {
          const unsigned i = grid.index(q);
          ghostflip::sheets::Moments m;
          const Vec3 xi = grid.sorted(q);
          grid.runs_near(xi, h, [&](unsigned s0, unsigned s1) {
            ghostflip::sheets::accumulate(m, X + s0, Y + s0, Z + s0, smass.data() + s0, s1 - s0, xi, inv_h2);
          });
          mo[i] = m;
          ratio[i] = ghostflip::sheets::stretch_ratio(m);
        }
        cpu_t.push_back((now() - s) * 1e3);
      }
      Row row{"sheet covariance (Eq. 1-4)", np, median(cpu_t), 0, 0};
      // sum |t| of each of the 11 sums, and the terms per point.
      std::vector<std::array<double, 11>> mag(np);
      std::vector<double> K(np, 0);
      double terms = 0;
      for (unsigned q = 0; q < slots; ++q) {
        const unsigned i = grid.index(q);
        const Vec3 xi = grid.sorted(q);
        std::array<double, 11> a{};
        grid.runs_near(xi, h, [&](unsigned s0, unsigned s1) {
          for (unsigned k = s0; k < s1; ++k) {
            const double ddx = std::abs(X[k] - xi.x), ddy = std::abs(Y[k] - xi.y), ddz = std::abs(Z[k] - xi.z);
            const double w = std::max(0.0, 1 - (ddx * ddx + ddy * ddy + ddz * ddz) * inv_h2);
            const double t[11] = {w,
                                  smass[k] * w,
                                  w * ddx,
                                  w * ddy,
                                  w * ddz,
                                  w * ddx * ddx,
                                  w * ddy * ddy,
                                  w * ddz * ddz,
                                  w * ddx * ddy,
                                  w * ddx * ddz,
                                  w * ddy * ddz};
            for (int e = 0; e < 11; ++e) a[e] += t[e];
          }
          K[i] += s1 - s0;
        });
        terms += K[i];
        mag[i] = a;
      }
      row.bytes = 32.0 * np + 32.0 * terms;  // each visited neighbour's position and mass
      if (!cpu_only) {
        g->set_buckets(buckets_of(grid), smass.data());
        std::vector<double> gm(11 * np), gr(np), gt;
        for (int r = 0; r < repeat; ++r) gt.push_back(g->sheet_moments(np, h, gm.data(), gr.data()));
        row.gpu_ms = median(gt);
        Compare sums, rat;
        size_t flags_differ = 0, decided = 0;
        const double ratio_bound = 64 * std::sqrt(kU), alpha2 = 0.2;
        for (size_t n = 0; n < np; ++n) {
          const ghostflip::sheets::Moments& m = mo[n];
          const double cpu[11] = {m.ws,    m.rho,   m.m1[0], m.m1[1], m.m1[2], m.m2[0],
                                  m.m2[1], m.m2[2], m.m2[3], m.m2[4], m.m2[5]};
          for (int e = 0; e < 11; ++e) sums.add(gm[11 * n + e], cpu[e], (2 * K[n] + 16) * kU * mag[n][e]);
          rat.add(gr[n], ratio[n], ratio_bound);
          if (std::abs(ratio[n] - alpha2) > ratio_bound) {
            ++decided;
            flags_differ += (gr[n] < alpha2) != (ratio[n] < alpha2);
          }
        }
        c.check(sums.worst <= 1, "sheet sums (Eq. 1-3, 11): " + sums.text());
        c.check(rat.worst <= 1, "sigma3/sigma1 (Eq. 4): " + rat.text());
        c.check(flags_differ == 0, "thin flags (ratio < 0.2) agree at all " + std::to_string(decided) +
                                       " particles not within the bound of alpha2 (" + std::to_string(flags_differ) +
                                       " differ)");
      }
      rows.push_back(row);
    }
  }

  std::printf(
      "\n| kernel | particles | CPU, 1 thread, ms | GPU ms | GPU / CPU speed | GPU GB/s (compulsory traffic) | of peak "
      "|\n");
  std::printf("| --- | --- | --- | --- | --- | --- | --- |\n");
  for (const Row& r : rows) {
    const double gbs = r.gpu_ms > 0 ? r.bytes / (r.gpu_ms * 1e-3) / 1e9 : 0;
    std::printf("| %s | %zu | %.1f | %.3f | %.0fx | %.0f | %.0f%% |\n", r.kernel.c_str(), r.particles, r.cpu_ms,
                r.gpu_ms, r.gpu_ms > 0 ? r.cpu_ms / r.gpu_ms : 0.0, gbs,
                dev.peak_gbs > 0 ? 100 * gbs / dev.peak_gbs : 0.0);
  }
  for (const Transfer& t : transfers) {
    double kernels = 0;
    for (const Row& r : rows)
      if (r.particles == t.particles && (r.kernel.rfind("P2G trilinear", 0) == 0 || r.kernel.rfind("G2P", 0) == 0 ||
                                         r.kernel.rfind("advection", 0) == 0))
        kernels += r.gpu_ms;
    std::printf(
        "\n%zu particles, a phase-by-phase port (P2G, G2P, advection on the GPU, the rest on the CPU): the copies "
        "per substep move %.0f MB in %.2f ms (%.1f GB/s), against %.3f ms of those kernels\n",
        t.particles, t.bytes / 1e6, t.ms, t.bytes / (t.ms * 1e-3) / 1e9, kernels);
  }
  std::printf("\n%d checks passed, %d failed\n", c.passed, c.failed);
  return c.failed ? 1 : 0;
}
