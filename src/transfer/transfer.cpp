#include "src/transfer/transfer.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace ghostflip::transfer {

using core::Box3i;
using core::floor_int;
using core::Vec3;
using grid::Field;
using grid::sample_offset;
using grid::Stagger;

namespace {

/// Deposits of particles n0 .. n1 - 1.
void deposit_trilinear(const Particles& p, size_t n0, size_t n1, const std::vector<double>& mass, int a, double inv_dx,
                       Field& mom, Field& wsum) {
  const Box3i& g = mom.ghosted();
  const Stagger s = mom.stagger();
  const long long sy = mom.stride(1), sz = mom.stride(2);
  for (size_t n = n0; n < n1; ++n) {
    const Vec3& x = p.position[n];
    int base[3];
    double t[3];
    bool interior = true;
    for (int c = 0; c < 3; ++c) {
      const double gx = x[c] * inv_dx - sample_offset(s, c);
      base[c] = floor_int(gx);
      t[c] = gx - base[c];
      interior = interior && base[c] >= g.lo[c] && base[c] + 1 < g.hi[c];
    }
    const double m = mass[n], mu = m * p.velocity[n][a];
    if (interior) {
      const long long o = mom.at(base[0], base[1], base[2]);
      for (int dk = 0; dk < 2; ++dk)
        for (int dj = 0; dj < 2; ++dj) {
          const double wjk = (dj ? t[1] : 1 - t[1]) * (dk ? t[2] : 1 - t[2]);
          const long long r = o + dj * sy + dk * sz;
          const double w0 = (1 - t[0]) * wjk, w1 = t[0] * wjk;
          mom.data()[r] += w0 * mu;
          wsum.data()[r] += w0 * m;
          mom.data()[r + 1] += w1 * mu;
          wsum.data()[r + 1] += w1 * m;
        }
      continue;
    }
    // Near the domain edge some of the eight samples do not exist.
    for (int dk = 0; dk < 2; ++dk)
      for (int dj = 0; dj < 2; ++dj)
        for (int di = 0; di < 2; ++di) {
          const int i = base[0] + di, j = base[1] + dj, k = base[2] + dk;
          if (!g.contains(i, j, k)) continue;
          const double w = (di ? t[0] : 1 - t[0]) * (dj ? t[1] : 1 - t[1]) * (dk ? t[2] : 1 - t[2]);
          mom(i, j, k) += w * mu;
          wsum(i, j, k) += w * m;
        }
  }
}

void deposit_sharp(const Particles& p, size_t n0, size_t n1, const std::vector<double>& mass, int a, double dx,
                   const P2GKernel& k, Field& mom, Field& wsum) {
  const Box3i& g = mom.ghosted();
  const Stagger s = mom.stagger();
  const double inv_dx = 1.0 / dx, hr = k.h * inv_dx;
  for (size_t n = n0; n < n1; ++n) {
    const Vec3& x = p.position[n];
    int lo[3], hi[3];
    double gx[3];
    for (int c = 0; c < 3; ++c) {
      gx[c] = x[c] * inv_dx - sample_offset(s, c);
      lo[c] = std::max(g.lo[c], static_cast<int>(std::ceil(gx[c] - hr)));
      hi[c] = std::min(g.hi[c] - 1, floor_int(gx[c] + hr));
    }
    const double m = mass[n], mu = m * p.velocity[n][a];
    for (int kk = lo[2]; kk <= hi[2]; ++kk)
      for (int j = lo[1]; j <= hi[1]; ++j)
        for (int i = lo[0]; i <= hi[0]; ++i) {
          const double rx = (i - gx[0]) * dx, ry = (j - gx[1]) * dx, rz = (kk - gx[2]) * dx;
          const double w = w_sharp(rx * rx + ry * ry + rz * rz, k.h, k.clamp);
          if (w <= 0) continue;
          mom(i, j, kk) += w * mu;
          wsum(i, j, kk) += w * m;
        }
  }
}

}  // namespace

void particles_to_grid(const Particles& p, const std::vector<double>& mass, const P2GKernel& kernel,
                       const Decomposition& dec, MacField& u, MacField& weight) {
  const double dx = dec.geometry().dx;
  const int h = dec.halo();
  // A pipeline over the three axes: the sums of an axis' ghost deposits
  // travel while the next axis deposits, and its refreshed ghosts while
  // the one after does (sum_halo in its two halves); each value gets the
  // same additions in the same order as with sum_halo after each axis.
  std::array<decomposition::HaloExchange, 3> sum_u, sum_w, fill_u, fill_w;
  auto sums_done = [&](int a) {
    sum_u[a].finish();
    sum_w[a].finish();
    fill_u[a] = dec.begin_fill_halo(u[a], h);
    fill_w[a] = dec.begin_fill_halo(weight[a], h);
  };
  for (int a = 0; a < 3; ++a) {
    u[a].fill(0);
    weight[a].fill(0);
    // In chunks, letting the previous axis' messages move between them
    // (HaloExchange::progress).
    constexpr size_t kChunk = 8192;
    for (size_t n0 = 0; n0 < p.size(); n0 += kChunk) {
      const size_t n1 = std::min(p.size(), n0 + kChunk);
      if (kernel.kind == Kernel::Trilinear)
        deposit_trilinear(p, n0, n1, mass, a, 1.0 / dx, u[a], weight[a]);
      else
        deposit_sharp(p, n0, n1, mass, a, dx, kernel, u[a], weight[a]);
      // In flight: the previous axis' sums and the one before's fills
      // (a finished or unstarted exchange does nothing).
      for (int b = 0; b < a; ++b)
        for (auto* e : {&sum_u[b], &sum_w[b], &fill_u[b], &fill_w[b]}) e->progress();
    }
    sum_u[a] = dec.begin_sum_halo(u[a], h);
    sum_w[a] = dec.begin_sum_halo(weight[a], h);
    if (a > 0) sums_done(a - 1);
  }
  sums_done(2);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int a = 0; a < 3; ++a) {
    fill_u[a].finish();
    fill_w[a].finish();
    double* uu = u[a].data();
    const double* ww = weight[a].data();
    for (size_t n = 0; n < u[a].size(); ++n) uu[n] = ww[n] > 0 ? uu[n] / ww[n] : nan;
  }
}

void grid_to_particles(Particles& p, const MacField& u, const MacField& u_old, double flip_ratio, double dx) {
  const double inv_dx = 1.0 / dx;
  for (size_t n = 0; n < p.size(); ++n) {
    Vec3 un, uo;
    grid::interpolate_pair(u, u_old, p.position[n], inv_dx, un, uo);
    p.velocity[n] = flip_ratio * (p.velocity[n] + un - uo) + (1 - flip_ratio) * un;
  }
}

void extrapolate(MacField& u, int layers, const Decomposition& dec) {
  // Frontier sweep: only invalid faces next to valid ones are visited, so the
  // cost follows the liquid's surface band, not the (mostly empty) box. An
  // axis' halo travels while the next axis is extrapolated.
  std::array<decomposition::HaloExchange, 3> halo;
  for (int a = 0; a < 3; ++a) {
    Field& f = u[a];
    const Box3i& g = f.ghosted();
    const long long st[3] = {f.stride(0), f.stride(1), f.stride(2)};
    double* d = f.data();
    std::vector<char> valid(f.size());
    for (size_t n = 0; n < f.size(); ++n) valid[n] = !std::isnan(d[n]);
    // Neighbour n +/- stride along c exists when the index stays in the box
    // (the position found with two divisions per visited face).
    const long long ex = g.extent(0), ey = g.extent(1), ez = g.extent(2);
    auto for_neighbours = [&](long long n, auto&& fn) {
      const long long i = n % ex, r = n / ex, j = r % ey, k = r / ey;
      if (i > 0) fn(n - st[0]);
      if (i + 1 < ex) fn(n + st[0]);
      if (j > 0) fn(n - st[1]);
      if (j + 1 < ey) fn(n + st[1]);
      if (k > 0) fn(n - st[2]);
      if (k + 1 < ez) fn(n + st[2]);
    };
    std::vector<long long> front;
    std::vector<char> queued(f.size(), 0);
    {
      long long n = 0;
      const int nx = g.extent(0), ny = g.extent(1), nz = g.extent(2);
      for (int k = 0; k < nz; ++k)
        for (int j = 0; j < ny; ++j)
          for (int i = 0; i < nx; ++i, ++n) {
            if (!valid[n]) continue;
            auto push = [&](long long m) {
              if (!valid[m] && !queued[m]) {
                queued[m] = 1;
                front.push_back(m);
              }
            };
            if (i > 0) push(n - 1);
            if (i + 1 < nx) push(n + 1);
            if (j > 0) push(n - st[1]);
            if (j + 1 < ny) push(n + st[1]);
            if (k > 0) push(n - st[2]);
            if (k + 1 < nz) push(n + st[2]);
          }
    }
    std::vector<std::pair<long long, double>> updates;
    for (int layer = 0; layer < layers && !front.empty(); ++layer) {
      for (int b = 0; b < a; ++b) halo[b].progress();
      updates.clear();
      for (long long n : front) {
        double sum = 0;
        int cnt = 0;
        for_neighbours(n, [&](long long m) {
          if (valid[m]) {
            sum += d[m];
            ++cnt;
          }
        });
        updates.emplace_back(n, sum / cnt);
      }
      std::vector<long long> next;
      for (const auto& [n, v] : updates) {
        d[n] = v;
        valid[n] = 1;
      }
      for (const auto& [n, v] : updates)
        for_neighbours(n, [&](long long m) {
          if (!valid[m] && !queued[m]) {
            queued[m] = 1;
            next.push_back(m);
          }
        });
      front.swap(next);
    }
    for (size_t n = 0; n < f.size(); ++n)
      if (!valid[n]) d[n] = 0;
    halo[a] = dec.begin_fill_halo(f, dec.halo());
  }
  for (auto& h : halo) h.finish();
}

}  // namespace ghostflip::transfer
