#include "src/pressure/volume.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

namespace ghostflip::pressure {

using core::Box3i;
using core::Index3;
using core::Phase;
using core::Vec3;
using grid::for_each;
using grid::Stagger;

VolumeParams parse_volume(const config::Table* t) {
  VolumeParams q;
  if (!t) return q;
  q.correction = t->boolean("correction", q.correction, "move particles out of compressed regions (and into voids)");
  q.mode = t->string("mode", q.mode, "what the correction changes", {"positions", "velocity"});
  q.tolerance = t->number("tolerance", q.tolerance, {0, 1},
                          "no correction while every cell's relative density error is below this");
  q.max_shift = t->number("max_shift", q.max_shift, config::positive(1),
                          "largest displacement of a particle per correction, in cells");
  q.every = static_cast<int>(t->integer("every", q.every, 1, 1000, "substeps between corrections"));
  return q;
}

VolumeStage::VolumeStage(const VolumeParams& params, const Decomposition& dec)
    : prm_(params), solver_(dec, "volume_", 1e-3) {}

std::string VolumeStage::describe() const {
  if (!prm_.correction) return "volume (off)";
  char b[128];
  std::snprintf(b, sizeof b,
                "volume correction (%s, every %d substeps, tolerance %g, shift <= %g dx, KSP prefix volume_)",
                prm_.mode.c_str(), prm_.every, prm_.tolerance, prm_.max_shift);
  return b;
}

void VolumeStage::density(const stage::FluidState& s, grid::Field& rho) const {
  const double dx = s.constants.grid.dx, inv_dx = 1 / dx;
  const Index3& n = s.constants.grid.cells;
  const Box3i& g = rho.ghosted();
  rho.fill(0);
  const particles::Particles& p = s.particles;
  const long long sy = rho.stride(1), sz = rho.stride(2);
  for (size_t i = 0; i < p.size(); ++i) {
    int base[3];
    double t[3];
    bool inside = true;  // all eight cells in the domain and the held box: no folding
    for (int a = 0; a < 3; ++a) {
      const double gx = p.position[i][a] * inv_dx - 0.5;  // cell centres at (i + 1/2) dx
      base[a] = core::floor_int(gx);
      t[a] = gx - base[a];
      inside = inside && base[a] >= std::max(g.lo[a], 0) && base[a] + 1 < std::min(g.hi[a], n[a]);
    }
    const double m = p.mass[i];
    if (inside) {
      double* r = rho.data() + rho.at(base[0], base[1], base[2]);
      for (int dk = 0; dk < 2; ++dk)
        for (int dj = 0; dj < 2; ++dj) {
          const double wjk = m * (dj ? t[1] : 1 - t[1]) * (dk ? t[2] : 1 - t[2]);
          double* q = r + dj * sy + dk * sz;
          q[0] += (1 - t[0]) * wjk;
          q[1] += t[0] * wjk;
        }
      continue;
    }
    for (int c = 0; c < 8; ++c) {
      Index3 idx;
      double w = m;
      for (int a = 0; a < 3; ++a) {
        const int up = (c >> a) & 1;
        int k = base[a] + up;
        if (k < 0) k = -k - 1;                // beyond a wall: its mirror cell
        if (k >= n[a]) k = 2 * n[a] - 1 - k;  // the lattice goes on into the wall
        idx[a] = k;
        w *= up ? t[a] : 1 - t[a];
      }
      if (g.contains(idx[0], idx[1], idx[2])) rho(idx[0], idx[1], idx[2]) += w;
    }
  }
  s.dec.sum_halo(rho);
  const double scale = 1 / (s.constants.density * dx * dx * dx);
  for (size_t k = 0; k < rho.size(); ++k) rho.data()[k] *= scale;
}

void VolumeStage::error(const stage::FluidState& s, grid::Field& e) const {
  // In place: each cell reads its own density only. Cells outside the owned
  // liquid end 0 (halos included: smoothed_max fills them).
  const Index3& n = s.constants.grid.cells;
  const Box3i own = s.dec.owned(Stagger::Cell);
  for_each(e.ghosted(), [&](int i, int j, int k) {
    if (!own.contains(i, j, k) || s.phi(i, j, k) >= 0) {
      e(i, j, k) = 0;
      return;
    }
    // Interior: every face closed (a wall) or fully open to a liquid cell.
    bool interior = true;
    for (int a = 0; a < 3 && interior; ++a)
      for (int side = 0; side < 2 && interior; ++side) {
        Index3 f{i, j, k}, nb{i, j, k};
        f[a] += side;
        nb[a] += side ? 1 : -1;
        const float wf = s.weights(a, f[0], f[1], f[2]);
        if (wf <= 0) continue;
        interior = wf >= 1 && nb[a] >= 0 && nb[a] < n[a] && s.phi(nb[0], nb[1], nb[2]) < 0;
      }
    const double err = e(i, j, k) - 1;
    e(i, j, k) = interior ? err : std::max(err, 0.0);
  });
}

double VolumeStage::smoothed_max(const stage::FluidState& s, grid::Field& e) const {
  // [1 2 1]/4 along each axis (walls mirror, air counts 0): the trilinear
  // deposit of a jittered lattice reads +-5% per cell (jitter 0.1 d0) where
  // the liquid is at rest density, a dipole from cell to cell that the
  // filter cancels (to 1.2%); a drift of the liquid, which spans cells,
  // passes. Triggered on the raw error, the correction moved the surface of
  // a still tank at 5e-3 m/s.
  const Index3& n = s.constants.grid.cells;
  s.dec.fill_halo(e);
  static constexpr double w[3] = {0.25, 0.5, 0.25};
  double worst = 0;
  for_each(s.dec.owned(Stagger::Cell), [&](int i, int j, int k) {
    if (s.phi(i, j, k) >= 0) return;
    double sum = 0;
    for (int c = -1; c <= 1; ++c)
      for (int b = -1; b <= 1; ++b)
        for (int a = -1; a <= 1; ++a) {
          Index3 q{i + a, j + b, k + c};
          for (int ax = 0; ax < 3; ++ax) q[ax] = std::clamp(q[ax], 0, n[ax] - 1);
          sum += w[a + 1] * w[b + 1] * w[c + 1] * e(q[0], q[1], q[2]);
        }
    worst = std::max(worst, std::abs(sum));
  });
  return s.dec.max(worst);
}

void VolumeStage::run(stage::FluidState& s) {
  if (!prm_.correction || substeps_++ % prm_.every != 0) return;
  // One field: the density, then in its place the error, which the solve
  // takes over and releases before its own peak of memory.
  grid::Field e = s.dec.make_field(Stagger::Cell, 0.0);
  double worst = 0;
  {
    Phase ph(density_event_);
    density(s, e);
    error(s, e);
    worst = smoothed_max(s, e);
  }
  last_max_ = worst;
  if (worst <= prm_.tolerance) return;
  // -div grad psi = e, psi = 0 at the free surface: A psi = dx^2 e.
  if (psi_.size() == 0) psi_ = s.dec.make_field(Stagger::Cell, 0.0);
  solver_.solve(std::move(e), s.phi, s.weights, psi_);  // warm start from the last correction
  ++solves_;
  Phase ph(shift_event_);
  grid::MacField shift = s.dec.make_mac();
  solver_.gradient(psi_, s.phi, s.weights, shift);  // -grad psi
  if (prm_.mode == "velocity") {
    // A volume source in the projection: div u gains e / dt, i.e. u += -grad psi / dt.
    const double inv_dt = 1 / s.dt;
    for (int a = 0; a < 3; ++a)
      for (size_t k = 0; k < s.u[a].size(); ++k) s.u[a].data()[k] += shift[a].data()[k] * inv_dt;
    return;
  }
  const double dx = s.constants.grid.dx, inv_dx = 1 / dx, limit = prm_.max_shift * dx, margin = 1e-3 * dx;
  const Vec3 L = s.constants.grid.size();
  const bool solids = s.solids.has_solids();
  particles::Particles& p = s.particles;
  for (size_t i = 0; i < p.size(); ++i) {
    Vec3 d = interpolate(shift, p.position[i], inv_dx);
    const double len = norm(d);
    if (len > limit) d = (limit / len) * d;
    const Vec3 x0 = p.position[i];
    Vec3 x = x0 + d;
    // Never into a solid: back along the shift to where it would enter (the
    // particle starts outside; pushing it out along the distance gradient
    // instead could take it through a thin solid's far side or round a corner).
    if (solids && s.solids.solid_distance(x) < margin) {
      double lo = 0, hi = 1;
      for (int it = 0; it < 40; ++it) {
        const double mid = 0.5 * (lo + hi);
        (s.solids.solid_distance(x0 + mid * d) >= margin ? lo : hi) = mid;
      }
      x = x0 + lo * d;
    }
    for (int a = 0; a < 3; ++a) x[a] = std::clamp(x[a], std::min(margin, x0[a]), std::max(L[a] - margin, x0[a]));
    p.position[i] = x;
  }
}

void VolumeStage::carry(stage::Carry& c, stage::FluidState& s) {
  // psi_ is the next solve's initial guess; before the first correction it
  // is zero, which an allocated zero field stands for exactly.
  if (psi_.size() == 0) psi_ = s.dec.make_field(Stagger::Cell, 0.0);
  c.field("psi", psi_);
  c.number("last_max", last_max_);
  c.count("solves", solves_);
  c.count("substeps", substeps_);
}

std::vector<stage::Column> VolumeStage::columns() const {
  return {{"volume_density_error"}, {"volume_solves"}};
}

std::vector<double> VolumeStage::values(const stage::FluidState&) {
  const double solves = static_cast<double>(solves_);
  solves_ = 0;
  return {last_max_, solves};
}

}  // namespace ghostflip::pressure
