#include "src/transfer/transfer.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace ghostflip::transfer {

using core::Box3i;
using grid::Field;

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
  // On one rank there are no halo messages to overlap: the three axes in
  // one pass over the particles (deposit_trilinear_mac), the same sums.
  for (int a = 0; a < 3; ++a) {
    u[a].fill(0);
    weight[a].fill(0);
  }
  if (dec.size() == 1 && kernel.kind == Kernel::Trilinear) {
    deposit_trilinear_mac(p, mass, 1.0 / dx, u, weight);
    for (int a = 0; a < 3; ++a) {
      sum_u[a] = dec.begin_sum_halo(u[a], h);
      sum_w[a] = dec.begin_sum_halo(weight[a], h);
      sums_done(a);
    }
  } else {
    for (int a = 0; a < 3; ++a) {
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
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int a = 0; a < 3; ++a) {
    fill_u[a].finish();
    fill_w[a].finish();
    double* uu = u[a].data();
    const double* ww = weight[a].data();
    for (size_t n = 0; n < u[a].size(); ++n) uu[n] = ww[n] > 0 ? uu[n] / ww[n] : nan;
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
    // One byte per face: valid, queued, and which box faces it lies on
    // (the neighbours that do not exist), so that a visited face's
    // neighbours need no division of its index.
    enum : unsigned char { kValid = 1, kQueued = 2, kLo = 4 };  // kLo << 2a: low side of axis a; << 2a + 1: high
    std::vector<unsigned char> state(f.size());
    const int nx = g.extent(0), ny = g.extent(1), nz = g.extent(2);
    {
      long long n = 0;
      for (int k = 0; k < nz; ++k)
        for (int j = 0; j < ny; ++j) {
          const unsigned char side = (j == 0 ? kLo << 2 : 0) | (j + 1 == ny ? kLo << 3 : 0) | (k == 0 ? kLo << 4 : 0) |
                                     (k + 1 == nz ? kLo << 5 : 0);
          for (int i = 0; i < nx; ++i, ++n)
            state[n] = side | (i == 0 ? kLo : 0) | (i + 1 == nx ? kLo << 1 : 0) | (std::isnan(d[n]) ? 0 : kValid);
        }
    }
    auto for_neighbours = [&](long long n, auto&& fn) {
      const unsigned char s = state[n];
      if (!(s & kLo)) fn(n - st[0]);
      if (!(s & kLo << 1)) fn(n + st[0]);
      if (!(s & kLo << 2)) fn(n - st[1]);
      if (!(s & kLo << 3)) fn(n + st[1]);
      if (!(s & kLo << 4)) fn(n - st[2]);
      if (!(s & kLo << 5)) fn(n + st[2]);
    };
    auto open = [&](long long m) { return !(state[m] & (kValid | kQueued)); };
    // The first front: the invalid faces with a valid neighbour. Inside the
    // box (no neighbour missing) a face's six neighbours are read at once
    // along each row, a loop of byte operations the compiler vectorises
    // (this pass reads every face of the box, twice per substep); the rows
    // and faces on the box's sides take for_neighbours. The front's order
    // does not change the values: a layer's updates all read the layers
    // before it.
    std::vector<long long> front;
    auto edge = [&](long long n) {
      if (state[n] & kValid) return;
      bool any = false;
      for_neighbours(n, [&](long long m) { any = any || (state[m] & kValid); });
      if (any) {
        state[n] |= kQueued;
        front.push_back(n);
      }
    };
    std::vector<unsigned char> hit(static_cast<size_t>(std::max(nx, 0)));
    for (int k = 0; k < nz; ++k)
      for (int j = 0; j < ny; ++j) {
        const long long row = j * st[1] + k * st[2];
        if (k == 0 || k + 1 == nz || j == 0 || j + 1 == ny || nx < 3) {
          for (int i = 0; i < nx; ++i) edge(row + i);
          continue;
        }
        edge(row);
        const unsigned char* v = state.data() + row;
        const long long sy = st[1], sz = st[2];
        for (int i = 1; i + 1 < nx; ++i)
          hit[i] = static_cast<unsigned char>(
              ~v[i] & (v[i - 1] | v[i + 1] | v[i - sy] | v[i + sy] | v[i - sz] | v[i + sz]) & kValid);
        for (int i = 1; i + 1 < nx; ++i)
          if (hit[i]) {
            state[row + i] |= kQueued;
            front.push_back(row + i);
          }
        edge(row + nx - 1);
      }
    std::vector<std::pair<long long, double>> updates;
    for (int layer = 0; layer < layers && !front.empty(); ++layer) {
      for (int b = 0; b < a; ++b) halo[b].progress();
      updates.clear();
      for (long long n : front) {
        double sum = 0;
        int cnt = 0;
        for_neighbours(n, [&](long long m) {
          if (state[m] & kValid) {
            sum += d[m];
            ++cnt;
          }
        });
        updates.emplace_back(n, sum / cnt);
      }
      std::vector<long long> next;
      for (const auto& [n, v] : updates) {
        d[n] = v;
        state[n] |= kValid;
      }
      for (const auto& [n, v] : updates)
        for_neighbours(n, [&](long long m) {
          if (open(m)) {
            state[m] |= kQueued;
            next.push_back(m);
          }
        });
      front.swap(next);
    }
    for (size_t n = 0; n < f.size(); ++n)
      if (!(state[n] & kValid)) d[n] = 0;
    halo[a] = dec.begin_fill_halo(f, dec.halo());
  }
  for (auto& h : halo) h.finish();
}

}  // namespace ghostflip::transfer
