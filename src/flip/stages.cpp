#include "src/flip/stages.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "src/core/error.hpp"
#include "src/flip/liquid.hpp"

namespace ghostflip::flip {

using core::Box3i;
using core::Index3;
using core::Phase;
using core::Vec3;
using grid::Field;
using grid::for_each;
using grid::Stagger;

LiquidStage::LiquidStage(const DistanceRadii& radii, bool write_liquid) : radii_(radii), write_liquid_(write_liquid) {}

void LiquidStage::run(FluidState& s) {
  particles::Particles halo;
  {
    Phase ph(halo_);
    halo = s.dec.gather_halo_particles(s.particles, std::max({s.constants.grid.dx, radii_.R, radii_.R_far}));
  }
  Phase ph(liquid_);
  liquid_distance(s.particles, halo, radii_, s.dec, &s.weights, s.phi);
  if (s.solids.has_solids()) extend_into_solids(s);
}

void LiquidStage::extend_into_solids(FluidState& s) {
  // A cell whose centre lies inside a solid holds no particle (they are kept
  // out), however much of it is open: as air (p = 0) it put a free surface
  // inside the liquid wherever a solid cuts the cells, and the liquid poured
  // into it (a still tank around a sphere reached 9 m/s in 0.4 s). Such a
  // cell is liquid when a liquid cell lies across one of its open faces:
  // the liquid's level set extended into the solid, so that the pressure
  // sees the solid through the face weights only.
  const double dx = s.constants.grid.dx;
  std::vector<core::Index3> become;
  // Only cells whose centre lies in the solids' bounding box can have it in
  // a solid: the rest of the box (most of it: the paper's stirring box is a
  // pool 12 cells deep under 180^3 cells) is not visited.
  for_each(s.solids.node_range(dx, 0, s.dec.owned(Stagger::Cell)), [&](int i, int j, int k) {
    if (s.phi(i, j, k) < 0) return;
    // Cheap tests first (this visits every air cell): a face the solid cuts
    // and a liquid cell across an open face; the distance only then.
    bool cut = false, beside_liquid = false;
    for (int a = 0; a < 3; ++a)
      for (const int side : {0, 1}) {
        core::Index3 f{i, j, k}, nb{i, j, k};
        f[a] += side;
        nb[a] += side ? 1 : -1;
        const float w = s.weights(a, f[0], f[1], f[2]);
        cut = cut || w < 1;
        if (w > 0 && s.phi.ghosted().contains(nb[0], nb[1], nb[2]) && s.phi(nb[0], nb[1], nb[2]) < 0)
          beside_liquid = true;
      }
    if (!cut || !beside_liquid) return;
    if (s.solids.solid_distance({(i + 0.5) * dx, (j + 0.5) * dx, (k + 0.5) * dx}) < 0) become.push_back({i, j, k});
  });
  for (const core::Index3& c : become) s.phi(c[0], c[1], c[2]) = -0.5 * dx;
  s.dec.fill_halo(s.phi);
}

std::vector<stage::GridOutput> LiquidStage::grid_outputs(const FluidState& s) const {
  if (!write_liquid_) return {};
  auto o = stage::GridOutput::named("grid", "grid", "liquid");
  o.type = stage::GridOutput::Type::UInt8;
  o.cells = s.constants.grid.cells;
  o.spacing = s.constants.grid.dx;
  o.owned = s.dec.owned(Stagger::Cell);
  o.values.reserve(static_cast<size_t>(o.owned.volume()));
  for_each(o.owned, [&](int i, int j, int k) { o.values.push_back(s.phi(i, j, k) < 0 ? 1.0 : 0.0); });
  return {o};
}

ToGridStage::ToGridStage(const transfer::P2GKernel& kernel, double alpha5, int layers)
    : kernel_(kernel), alpha5_(alpha5), layers_(layers) {}

std::string ToGridStage::describe() const {
  char b[128];
  std::snprintf(b, sizeof b, "P2G (%s, alpha5 %g, mass %s), extrapolate",
                kernel_.kind == transfer::Kernel::Sharp ? "sharp" : "trilinear", alpha5_, ghost_ ? "m_G" : "m");
  return b;
}

void ToGridStage::run(FluidState& s) {
  {
    Phase ph(p2g_);
    // Eq. 10 with the transfer mass; u_old holds the summed weights meanwhile.
    transfer::particles_to_grid(s.particles, s.transfer_masses(), kernel_, s.dec, s.u, s.u_old);
    if (!s.face_density.empty()) face_density(s);
  }
  Phase ph(extrapolate_);
  transfer::extrapolate(s.u, layers_, s.dec);
  for (int a = 0; a < 3; ++a) std::copy(s.u[a].data(), s.u[a].data() + s.u[a].size(), s.u_old[a].data());
}

void ToGridStage::face_density(FluidState& s) const {
  // Eq. 11 with m_G over Eq. 11 with the stored mass, both with P2G's kernel
  // in place of W_smooth: rho_G / rho at each face. The ratio, not
  // sum m_G W / (rho0 dx^3), because near the free surface the deposit
  // falls with the number of particles the kernel reaches, and 1 / rho would
  // grow there without bound; the ratio is 1 wherever m_G = m. Clamped to
  // [1/4, 4]: m_G ranges over 0.5 to 2 m0 in the dam break (ghost-mass.md).
  grid::MacField u = s.dec.make_mac(), stored = s.dec.make_mac();
  transfer::particles_to_grid(s.particles, s.particles.mass, kernel_, s.dec, u, stored);
  for (int a = 0; a < 3; ++a) {
    const double* ghost = s.u_old[a].data();  // the summed m_G weights (Eq. 10's denominator)
    const double* plain = stored[a].data();
    double* rho = s.face_density[a].data();
    for (size_t n = 0; n < s.face_density[a].size(); ++n)
      rho[n] = plain[n] > 0 ? std::clamp(ghost[n] / plain[n], 0.25, 4.0) : 1.0;
  }
}

void ForcesStage::run(FluidState& s) {
  Phase ph(forces_);
  for (int a = 0; a < 3; ++a) {
    const double g = s.constants.gravity[a] * s.kick_dt;
    if (g == 0) continue;
    double* u = s.u[a].data();
    for (size_t n = 0; n < s.u[a].size(); ++n) u[n] += g;
  }
}

std::string ToParticlesStage::describe() const {
  char b[64];
  std::snprintf(b, sizeof b, "G2P (flip %g per %g s)", flip_, ratio_time_);
  return b;
}

void ToParticlesStage::run(FluidState& s) {
  if (fused_) return;
  Phase ph(g2p_);
  transfer::grid_to_particles(s.particles, s.u, s.u_old, substep_ratio(s.dt), s.constants.grid.dx);
}

void AdvectionStage::run(FluidState& s) {
  Phase ph(advect_);
  // Particles end outside the solids where those are at the end of the
  // substep. The time step keeps a solid's motion within half its
  // thickness per substep, or a cell (MovingSolidsStage::max_dt), so a
  // particle the solid sweeps over ends inside it, and goes back along its
  // path in the solid's frame to the side it came from: no particle tunnels
  // through a moving wall.
  const double dx = s.constants.grid.dx, inv_dx = 1.0 / dx, margin = 1e-3 * dx;
  const double cells = grid_cfl(s);
  frame_cfl_ = std::max(frame_cfl_, cells);
  // Sub-steps that keep each within cfl cells of the grid's speed bound,
  // for every particle; or, with a larger substep_cfl, each particle's own.
  const bool each = substep_cfl_ > cfl_;
  const int sub = each ? 1 : std::max(1, static_cast<int>(std::ceil(cells / cfl_ - 1e-12)));
  frame_subcycles_ += sub - 1;
  const double dt = s.dt / sub;
  // Where this rank's ghost cells still hold every sample of the trilinear
  // stencil: the owned box grown by reach_cells, on axes that have a
  // neighbour rank (at the domain's walls the clamp is the wall's constant
  // extension and the solids keep particles inside).
  const Box3i own = s.dec.owned(Stagger::Cell);
  const double reach = reach_cells(cfl_) * dx;
  Vec3 lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = own.lo[a] > 0 ? own.lo[a] * dx - reach : -1e300;
    hi[a] = own.hi[a] < s.constants.grid.cells[a] ? own.hi[a] * dx + reach : 1e300;
  }
  long long counts[2] = {0, 0};  // particle samples that left the ghost cells; particles that sub-cycled
  auto check = [&](const Vec3& x) {
    for (int a = 0; a < 3; ++a) counts[0] += x[a] < lo[a] || x[a] > hi[a];
  };
  // An RK2 step from x0 (at t0) through xm to x1: both samples checked, and
  // never ending inside a solid or outside the domain: else the last valid
  // position (out of where a moving solid has gone, along its path).
  auto land = [&](const Vec3& x0, const Vec3& xm, Vec3 x1, double t0) {
    check(xm);
    check(x1);
    if (!s.solids.project_out_moving(x1, x0, t0, margin)) {
      x1 = x0;
      s.solids.project_out_moving(x1, x0, t0, margin);
    }
    return x1;
  };
  // The longest move (squared, m^2): how close the substep came to the
  // ghost cells' reach (stats.csv's max_move).
  double move2 = 0;
  auto moved = [&](const Vec3& from, const Vec3& to) {
    const Vec3 d = to - from;
    move2 = std::max(move2, dot(d, d));
  };
  particles::Particles& p = s.particles;
  double move_bound = 0;  // cells: the longest move, or with sub > 1 the sum of each sub-step's longest
  if (each) {
    counts[1] = advect_each(s, land, moved);
    move_bound = std::sqrt(move2) * inv_dx;
  } else {
    const double flip = g2p_ ? g2p_->substep_ratio(s.dt) : 0;
    // Each sub-step ends outside the solids as they stand at its end: a
    // sub-step that ended inside a wall would sample the wall's velocity and
    // the next could carry the particle through to its far side.
    for (int k = 0; k < sub; ++k) {
      const double t0 = s.time + k * dt;
      if (s.solids.moving()) s.solids.set_time(k + 1 == sub ? s.time + s.dt : t0 + dt);
      const bool with_g2p = g2p_ && k == 0;
      move2 = 0;
      for (size_t n = 0; n < p.size(); ++n) {
        const Vec3 x0 = p.position[n];
        // RK2 (midpoint) through the grid velocity.
        Vec3 xm, x1;
        if (with_g2p)
          transfer::g2p_rk2_midpoint(s.u, s.u_old, flip, x0, dt, inv_dx, p.velocity[n], xm, x1);
        else
          transfer::rk2_midpoint(s.u, x0, dt, inv_dx, xm, x1);
        x1 = land(x0, xm, x1, t0);
        moved(x0, x1);
        p.position[n] = x1;
      }
      move_bound += std::sqrt(move2) * inv_dx;
    }
  }
  s.dec.sum(counts, 2);
  frame_move_ = std::max(frame_move_, s.dec.max(move_bound));
  frame_subcycled_ += static_cast<double>(counts[1]);
  if (const long long bad = counts[0]; bad > 0)
    throw core::Unstable("step " + std::to_string(s.steps + 1) + " (t = " + std::to_string(s.time + s.dt) +
                         " s): " + std::to_string(bad) + " particle samples beyond the " +
                         std::to_string(s.dec.halo()) + " ghost cells (the grid moves " + std::to_string(cells) +
                         " cells in this substep, the halo holds " + std::to_string(reach_cells(cfl_)) +
                         (each ? "); lower time.substep_cfl" : "); lower time.cfl"));
}

template <class Land, class Moved>
long long AdvectionStage::advect_each(FluidState& s, Land& land, Moved& moved) {
  particles::Particles& p = s.particles;
  const double dx = s.constants.grid.dx, inv_dx = 1.0 / dx, dt = s.dt, t_end = s.time + s.dt;
  const double flip = g2p_ ? g2p_->substep_ratio(s.dt) : 0;
  // A particle's level L: 2^L equal steps, the fewest that keep its speed
  // at its start within cfl cells per step. 2^20 steps would be a particle
  // moving a million cfl per substep: past the ghost cells long before.
  constexpr int kMaxLevel = 20;
  std::vector<std::vector<size_t>> level(kMaxLevel + 1);
  if (s.solids.moving()) s.solids.set_time(t_end);
  const double step = cfl_ * dx;  // the most a step may carry a particle at its start's speed
  for (size_t n = 0; n < p.size(); ++n) {
    const Vec3 x0 = p.position[n];
    Vec3 u0;
    if (g2p_) {
      // G2P's sample is the first RK2 stage's (g2p_rk2_midpoint).
      Vec3 uo;
      grid::interpolate_pair(s.u, s.u_old, x0, inv_dx, u0, uo);
      p.velocity[n] = transfer::flip_blend(p.velocity[n], u0, uo, flip);
    } else {
      u0 = grid::interpolate(s.u, x0, inv_dx);
    }
    const double reach = norm(u0) * dt;
    if (reach > step) {
      const int l = std::min(kMaxLevel, static_cast<int>(std::ceil(std::log2(reach / step) - 1e-12)));
      level[std::max(1, l)].push_back(n);
      continue;
    }
    const Vec3 xm = x0 + (0.5 * dt) * u0;
    const Vec3 x1 = land(x0, xm, x0 + dt * grid::interpolate(s.u, xm, inv_dx), s.time);
    moved(x0, x1);
    p.position[n] = x1;
  }
  // The faster few, level by level: each of a level's steps ends where the
  // solids stand at its end (as the grid-wide sub-steps do), and the last
  // leaves them at the end of the substep.
  long long subcycled = 0;
  std::vector<Vec3> start;
  for (int l = 1; l <= kMaxLevel; ++l) {
    const std::vector<size_t>& in = level[l];
    if (in.empty()) continue;
    subcycled += static_cast<long long>(in.size());
    start.resize(in.size());
    for (size_t i = 0; i < in.size(); ++i) start[i] = p.position[in[i]];
    const int m = 1 << l;
    const double h = dt / m;
    for (int j = 0; j < m; ++j) {
      const double t0 = s.time + j * h;
      if (s.solids.moving()) s.solids.set_time(j + 1 == m ? t_end : t0 + h);
      for (const size_t n : in) {
        const Vec3 x0 = p.position[n];
        Vec3 xm, x1;
        transfer::rk2_midpoint(s.u, x0, h, inv_dx, xm, x1);
        p.position[n] = land(x0, xm, x1, t0);
      }
    }
    for (size_t i = 0; i < in.size(); ++i) moved(start[i], p.position[in[i]]);
  }
  return subcycled;
}

double AdvectionStage::grid_cfl(const FluidState& s) const {
  // |trilinear sample of u_a| <= max |u_a| over the faces, so the speed of
  // any sample is at most the norm of the three maxima.
  double m2 = 0;
  for (int a = 0; a < 3; ++a) {
    double m = 0;
    const double* u = s.u[a].data();
    for (size_t n = 0; n < s.u[a].size(); ++n) m = std::max(m, std::abs(u[n]));
    m2 += m * m;
  }
  return std::sqrt(s.dec.max(m2)) * s.dt / s.constants.grid.dx;
}

std::vector<stage::Column> AdvectionStage::columns() const {
  return {{"grid_cfl"}, {"advection_subcycles"}, {"max_move"}, {"subcycled_particles"}};  // stats.csv only
}

std::vector<double> AdvectionStage::values(const FluidState&) {
  const std::vector<double> v{frame_cfl_, static_cast<double>(frame_subcycles_), frame_move_, frame_subcycled_};
  frame_cfl_ = 0;
  frame_subcycles_ = 0;
  frame_move_ = 0;
  frame_subcycled_ = 0;
  return v;
}

namespace {
/// Counting sort by owned cell (x fastest). Ties keep their order, so the
/// sort is stable.
void sort_by_cell(particles::Particles& p, const Decomposition& dec) {
  const Box3i own = dec.owned(Stagger::Cell);
  const size_t np = p.size();
  auto key = [&](size_t i) {
    Index3 c = dec.cell_of(p.position[i]);
    for (int a = 0; a < 3; ++a) c[a] = std::clamp(c[a], own.lo[a], own.hi[a] - 1);
    return (c[0] - own.lo[0]) + own.extent(0) * ((c[1] - own.lo[1]) + own.extent(1) * (c[2] - own.lo[2]));
  };
  // Each particle's cell once (4 bytes per particle, freed before the
  // permutation, whose 8-byte scratch is the larger).
  std::vector<unsigned> keys(np);
  std::vector<unsigned> start(static_cast<size_t>(own.volume()) + 1, 0);
  for (size_t i = 0; i < np; ++i) ++start[(keys[i] = static_cast<unsigned>(key(i))) + 1];
  for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  std::vector<unsigned> order(np);
  for (size_t i = 0; i < np; ++i) order[start[keys[i]]++] = static_cast<unsigned>(i);
  std::vector<unsigned>().swap(keys);
  std::vector<unsigned>().swap(start);
  p.permute(order);
}
}  // namespace

void MigrationStage::run(FluidState& s) {
  Phase ph(migrate_);
  s.dec.migrate(s.particles);
  sort_by_cell(s.particles, s.dec);
}

MovingSolidsStage::MovingSolidsStage(FluidState& s, double cfl) : cfl_(cfl) {
  s.u_solid = s.dec.make_mac();
}

double MovingSolidsStage::max_dt(const FluidState& s) const {
  const double speed = s.solids.max_speed(), dx = s.constants.grid.dx;
  const double cells = std::min(cfl_, std::max(1.0, 0.5 * s.solids.thinnest_moving() / dx));
  return speed > 0 ? cells * dx / speed : std::numeric_limits<double>::infinity();
}

void MovingSolidsStage::run(FluidState& s) {
  // The geometry at the start of the substep: face weights and the solid's
  // velocity on every face (its normal component), the boundary condition
  // u . n = u_solid . n of the projection. The container walls stay at rest.
  Phase ph(solids_);
  s.solids.set_time(s.time);
  s.weights = solids::compute_face_weights(s.solids, s.dec);
  const double dx = s.constants.grid.dx;
  const Index3& n = s.constants.grid.cells;
  // Faces away from the solids are open (weight 1) and keep 0: only those
  // near the solids (the faces whose corners node_range holds) are visited.
  for (int a = 0; a < 3; ++a) {
    Field& us = s.u_solid[a];
    us.fill(0.0);
    for_each(s.solids.node_range(dx, 1, us.ghosted()), [&](int i, int j, int k) {
      const Index3 idx{i, j, k};
      // Only the closed part of a face carries the solid's velocity (the
      // projection weighs it by 1 - w): open faces and the walls keep 0.
      if (idx[a] <= 0 || idx[a] >= n[a] || s.weights(a, i, j, k) >= 1) {
        us(i, j, k) = 0;
        return;
      }
      Vec3 x{(i + 0.5) * dx, (j + 0.5) * dx, (k + 0.5) * dx};
      x[a] -= 0.5 * dx;  // the face centre
      us(i, j, k) = s.solids.velocity(x)[a];
    });
  }
}

}  // namespace ghostflip::flip
