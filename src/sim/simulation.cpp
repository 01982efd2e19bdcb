#include "src/sim/simulation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "src/core/compensated_sum.hpp"
#include "src/core/events.hpp"
#include "src/core/petsc_check.hpp"
#include "src/grid/liquid.hpp"

namespace ghostflip {

namespace {
/// splitmix64: a stateless hash, so the jitter of a particle depends only on
/// (seed, its id) and not on which rank seeds it.
std::uint64_t mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}
double uniform(std::uint64_t seed, std::uint64_t id, int c) {
  return (mix(mix(seed) ^ mix(id * 3 + c)) >> 11) * 0x1.0p-53;
}

bool in_fluid(const Scene& s, const Vec3& x) {
  for (const auto& b : s.fluid_blocks)
    if (x.x >= b.lo.x && x.x < b.hi.x && x.y >= b.lo.y && x.y < b.hi.y && x.z >= b.lo.z && x.z < b.hi.z) return true;
  for (const auto& sp : s.fluid_spheres)
    if (norm(x - sp.center) < sp.radius) return true;
  return false;
}
Vec3 fluid_velocity(const Scene& s, const Vec3& x) {
  for (const auto& b : s.fluid_blocks)
    if (x.x >= b.lo.x && x.x < b.hi.x && x.y >= b.lo.y && x.y < b.hi.y && x.z >= b.lo.z && x.z < b.hi.z)
      return b.velocity;
  for (const auto& sp : s.fluid_spheres)
    if (norm(x - sp.center) < sp.radius) return sp.velocity;
  return {};
}
}  // namespace

int required_halo(const Scene& scene) {
  int h = static_cast<int>(std::ceil(scene.cfl)) + 2;
  if (scene.kernel == Kernel::Sharp)
    h = std::max(h, static_cast<int>(std::ceil(scene.sharp_radius * scene.d0() / scene.grid.dx)) + 1);
  return std::max(h, 3);
}

Simulation::Simulation(const Scene& scene, const Decomposition& dec)
    : scene_(scene),
      dec_(dec),
      solids_(scene),
      weights_(compute_face_weights(solids_, dec)),
      u_(MacField::make(dec)),
      u_old_(MacField::make(dec)),
      phi_(dec.make_field(Stagger::Cell, 1.0)),
      q_(dec.make_field(Stagger::Cell, 0.0)),
      pressure_(dec) {
  if (solids_.moving()) u_solid_ = MacField::make(dec);
  Events::get();
  kernel_.kind = scene.kernel;
  kernel_.h = scene.sharp_radius * scene.d0();
  kernel_.clamp = scene.sharp_clamp;
  extrapolation_layers_ = std::min(dec.halo(), static_cast<int>(std::ceil(scene.cfl)) + 2);
  seed();
  if (scene.thin_sheets) {
    sheets_ = std::make_unique<SheetStage>(scene, dec, particles_);
    sheets_->set_valid_position([this](const Vec3& x) { return solids_.distance(x) > 1e-3 * scene_.grid.dx; });
  }
  if (scene.ghost_mass) {  // the scene loader guarantees thin_sheets
    ghost_ = std::make_unique<GhostMass>(scene, dec, particles_);
    sheets_->set_density_mass(ghost_->slot());
  }
  if (scene.surface) {
    // Anisotropic kernels reuse the sheet stage's covariance (the loader
    // guarantees thin_sheets).
    const long cov = scene.surface_params.anisotropic ? static_cast<long>(sheets_->keep_covariance(particles_)) : -1;
    surface_ = std::make_unique<SurfaceStage>(scene, dec, cov);
  }
  update_liquid();  // frame 0 shows the liquid cells too
}

void Simulation::reconstruct_surface() {
  if (!surface_) return;
  // Anisotropic kernels read the covariance the sheet stage stored in the
  // last substep (the one before a written frame computes it exactly). Frame
  // 0 comes before any sheet pass: its covariance is zero, its kernels
  // isotropic.
  surface_->reconstruct(particles_);
}

std::string Simulation::pipeline() const {
  // The stages in the order a substep runs them, with the parameters that
  // shape them; printed at start and stored in every frame.
  char b[512];
  std::string out = "[";
  if (sheets_) {
    const SheetParams& q = scene_.sheets;
    std::snprintf(b, sizeof b,
                  "thin sheets (alpha1 %g, alpha2 %g, alpha3 %g, alpha4 %g, alpha6 %g, alpha7 %g, removal %s, "
                  "budget %lld, mass %s), ",
                  q.alpha1, q.alpha2, q.alpha3, q.alpha4, q.alpha6, q.alpha7, q.removal_both ? "both" : "either",
                  q.max_particles, ghost_ ? "ghost" : "split");
    out += b;
  }
  if (ghost_) {
    std::snprintf(b, sizeof b, "ghost mass (alpha5 %g, sigma_target %.9g kg), ", scene_.sharp_radius,
                  ghost_->sigma_target());
    out += b;
  }
  std::snprintf(b, sizeof b,
                "halo particles, liquid distance, P2G (%s, alpha5 %g, mass %s), extrapolate, gravity, pressure (KSP "
                "prefix pressure_), extrapolate, G2P (flip %g), RK2 advect, migrate]",
                scene_.kernel == Kernel::Sharp ? "sharp" : "trilinear", scene_.sharp_radius, ghost_ ? "m_G" : "m",
                scene_.flip_ratio);
  out += b;
  if (surface_) out += "; " + surface_->describe();
  return out;
}

const std::vector<double>& Simulation::p2g_mass() const {
  return ghost_ ? particles_.attribute(ghost_->slot()) : particles_.mass;
}

std::vector<std::string> Simulation::stage_stat_names() const {
  std::vector<std::string> n;
  if (sheets_) n = {"thin", "inserted", "removed", "budget_reached", "inserted_mass_min", "inserted_mass_mean"};
  if (ghost_)
    for (const char* c : {"ghost_mass_sum", "ghost_mass_min", "ghost_mass_max"}) n.emplace_back(c);
  if (surface_)
    for (const char* c : {"surface_triangles", "surface_area", "surface_volume"}) n.emplace_back(c);
  return n;
}

std::vector<double> Simulation::take_stage_stats() {
  std::vector<double> v;
  if (sheets_) {
    // Inserted particles: the mass P2G gives them (m_G with ghost_mass, else
    // the split mass), over all inserted particles alive at the frame.
    long long thin = 0, n_ins = 0;
    double ins_min = 1e300;
    CompensatedSum ins_sum;
    const auto& t = particles_.attribute(particles_.find_attribute("thin"));
    const auto& ins = particles_.attribute(particles_.find_attribute("inserted"));
    const auto& m = p2g_mass();
    for (size_t i = 0; i < particles_.size(); ++i) {
      thin += t[i] != 0;
      if (ins[i] == 0) continue;
      ++n_ins;
      ins_min = std::min(ins_min, m[i]);
      ins_sum.add(m[i]);
    }
    n_ins = dec_.sum(n_ins);
    const double ins_total = dec_.sum(ins_sum.value());
    ins_min = dec_.min(ins_min);
    v = {static_cast<double>(dec_.sum(thin)), static_cast<double>(frame_inserted_),
         static_cast<double>(frame_removed_), frame_budget_ ? 1.0 : 0.0,
         n_ins > 0 ? ins_min : 0.0,           n_ins > 0 ? ins_total / static_cast<double>(n_ins) : 0.0};
    frame_inserted_ = frame_removed_ = 0;
    frame_budget_ = false;
  }
  if (ghost_) {
    const GhostReport g = ghost_->report(particles_);
    v.insert(v.end(), {g.sum, g.min, g.max});
  }
  if (surface_) {
    const SurfaceMeasures& m = surface_->measures();
    v.insert(v.end(), {static_cast<double>(m.triangles), m.area, m.volume});
  }
  return v;
}

void Simulation::update_liquid() {
  const Events& ev = Events::get();
  Particles halo;
  {
    Phase ph(ev.halo);
    halo = dec_.gather_halo_particles(particles_, scene_.grid.dx);
  }
  Phase ph(ev.liquid);
  liquid_distance(particles_, halo, scene_.particle_radius * scene_.d0(), dec_, phi_);
}

void Simulation::seed() {
  const int ppa = scene_.particles_per_axis;
  const double dx = scene_.grid.dx, d0 = scene_.d0();
  const double m0 = scene_.density * d0 * d0 * d0;
  const Index3& n = scene_.grid.cells;
  const Box3i own = dec_.owned(Stagger::Cell);
  // Two passes (count, then fill) so the arrays are allocated exactly once:
  // growth by doubling would leave up to half of them unused.
  for (int pass = 0; pass < 2; ++pass) {
    size_t count = 0;
    for_each(own, [&](int i, int j, int k) {
      const long long cell = i + static_cast<long long>(n[0]) * (j + static_cast<long long>(n[1]) * k);
      for (int c = 0; c < ppa; ++c)
        for (int b = 0; b < ppa; ++b)
          for (int a = 0; a < ppa; ++a) {
            const std::int64_t id = cell * ppa * ppa * ppa + a + ppa * (b + ppa * c);
            const int sub[3] = {a, b, c};
            const int idx[3] = {i, j, k};
            Vec3 x;
            for (int ax = 0; ax < 3; ++ax) {
              const double jit = scene_.jitter * (2 * uniform(scene_.seed, id, ax) - 1);
              x[ax] = idx[ax] * dx + (sub[ax] + 0.5 + jit) * d0;
            }
            if (!in_fluid(scene_, x) || solids_.distance(x) <= 0) continue;
            if (pass == 0)
              ++count;
            else
              particles_.push_back(x, fluid_velocity(scene_, x), m0, id);
          }
    });
    if (pass == 0) particles_.reserve(count);
  }
}

double Simulation::stable_dt() const {
  double vmax = 0;
  for (const Vec3& v : particles_.velocity) vmax = std::max(vmax, dot(v, v));
  vmax = std::sqrt(dec_.max(vmax));
  // Bound the speed the step can reach: gravity adds |g| max_dt at most.
  const double speed = vmax + norm(scene_.gravity) * scene_.max_dt;
  double dt = scene_.max_dt;
  if (speed > 0) dt = std::min(dt, scene_.cfl * scene_.grid.dx / speed);
  // A moving solid advances at most one cell per substep (see step()).
  const double solid = solids_.max_speed();
  if (solid > 0) dt = std::min(dt, std::min(scene_.cfl, 1.0) * scene_.grid.dx / solid);
  return dt;
}

void Simulation::sort_by_cell() {
  // Counting sort by owned cell (x fastest): P2G and G2P then walk memory in
  // grid order. Ties keep their order, so the sort is stable.
  const Box3i own = dec_.owned(Stagger::Cell);
  const size_t np = particles_.size();
  auto key = [&](size_t p) {
    Index3 c = dec_.cell_of(particles_.position[p]);
    for (int a = 0; a < 3; ++a) c[a] = std::clamp(c[a], own.lo[a], own.hi[a] - 1);
    return (c[0] - own.lo[0]) + own.extent(0) * ((c[1] - own.lo[1]) + own.extent(1) * (c[2] - own.lo[2]));
  };
  std::vector<unsigned> start(static_cast<size_t>(own.volume()) + 1, 0);
  for (size_t p = 0; p < np; ++p) ++start[key(p) + 1];
  for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  std::vector<unsigned> order(np);
  for (size_t p = 0; p < np; ++p) order[start[key(p)]++] = static_cast<unsigned>(p);
  particles_.permute(order);
}

void Simulation::advect(double dt) {
  const double inv_dx = 1.0 / scene_.grid.dx, margin = 1e-3 * scene_.grid.dx;
  for (size_t p = 0; p < particles_.size(); ++p) {
    const Vec3 x0 = particles_.position[p];
    // RK2 (midpoint) through the grid velocity.
    const Vec3 xm = x0 + (0.5 * dt) * interpolate(u_, x0, inv_dx);
    Vec3 x1 = x0 + dt * interpolate(u_, xm, inv_dx);
    // Never end inside a solid or outside the domain: else the last valid
    // position (out of where a moving solid has gone, along its path).
    if (!solids_.project_out_moving(x1, x0, time_, margin)) {
      x1 = x0;
      solids_.project_out_moving(x1, x0, time_, margin);
    }
    particles_.position[p] = x1;
  }
}

void Simulation::update_moving_solids() {
  // The geometry at the start of the substep: face weights and the solid's
  // velocity on every face (its normal component), the boundary condition
  // u . n = u_solid . n of the projection. The container walls stay at rest.
  Phase ph(Events::get().solids);
  solids_.set_time(time_);
  weights_ = compute_face_weights(solids_, dec_);
  const double dx = scene_.grid.dx;
  const Index3& n = dec_.geometry().cells;
  for (int a = 0; a < 3; ++a) {
    Field& us = u_solid_[a];
    for_each(us.ghosted(), [&](int i, int j, int k) {
      const Index3 idx{i, j, k};
      // Only the closed part of a face carries the solid's velocity (the
      // projection weighs it by 1 - w): open faces and the walls keep 0.
      if (idx[a] <= 0 || idx[a] >= n[a] || weights_(a, i, j, k) >= 1) {
        us(i, j, k) = 0;
        return;
      }
      Vec3 x{(i + 0.5) * dx, (j + 0.5) * dx, (k + 0.5) * dx};
      x[a] -= 0.5 * dx;  // the face centre
      us(i, j, k) = solids_.velocity(x)[a];
    });
  }
}

void Simulation::step(double dt, bool output_follows) {
  const Events& ev = Events::get();
  const double dx = scene_.grid.dx;
  if (solids_.moving()) update_moving_solids();
  if (sheets_) {  // paper section 3, steps 1-4: thin particles, candidates, insertion, removal
    const SheetReport r = sheets_->run(particles_, output_follows);
    frame_inserted_ += r.inserted;
    frame_removed_ += r.removed;
    frame_budget_ = frame_budget_ || r.budget_reached;
  }
  if (ghost_) ghost_->run(particles_);  // paper section 3.2, step 5: Eq. 15-19, inserted particles included
  update_liquid();
  {
    Phase ph(ev.p2g);
    particles_to_grid(particles_, p2g_mass(), kernel_, dec_, u_, u_old_);  // step 6: m_G with ghost_mass
  }
  {
    Phase ph(ev.extrapolate);
    extrapolate(u_, extrapolation_layers_, dec_);
    for (int a = 0; a < 3; ++a) std::copy(u_[a].data(), u_[a].data() + u_[a].size(), u_old_[a].data());
  }
  {
    Phase ph(ev.forces);
    for (int a = 0; a < 3; ++a) {
      const double g = scene_.gravity[a] * dt;
      if (g == 0) continue;
      for (size_t n = 0; n < u_[a].size(); ++n) u_[a].data()[n] += g;
    }
  }
  try {
    last_projection_ = pressure_.project(u_, phi_, weights_, q_, solids_.moving() ? &u_solid_ : nullptr);
    // (logs gfPressureBuild, gfPressureSolve)
  } catch (const SolverDiverged& e) {
    throw SolverDiverged(
        "step " + std::to_string(steps_ + 1) + " (t = " + std::to_string(time_ + dt) + " s): " + e.what(), e.iterations,
        e.reason);
  }
  {
    Phase ph(ev.extrapolate);
    // Faces not next to a liquid cell get values extrapolated from the liquid
    // (every particle lies in a liquid cell, so it only samples those).
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (int a = 0; a < 3; ++a) {
      Field& ua = u_[a];
      for_each(ua.ghosted(), [&](int i, int j, int k) {
        if (weights_(a, i, j, k) <= 0) return;
        Index3 lo{i, j, k};
        lo[a] -= 1;
        const bool l = phi_.ghosted().contains(lo[0], lo[1], lo[2]) && phi_(lo[0], lo[1], lo[2]) < 0;
        const bool h = phi_.ghosted().contains(i, j, k) && phi_(i, j, k) < 0;
        if (!l && !h) ua(i, j, k) = nan;
      });
    }
    extrapolate(u_, extrapolation_layers_, dec_);
  }
  {
    Phase ph(ev.g2p);
    grid_to_particles(particles_, u_, u_old_, scene_.flip_ratio, dx);
  }
  {
    Phase ph(ev.advect);
    // Particles end outside the solids where those are at the end of the
    // substep. The time step keeps a solid's motion below one cell per
    // substep (stable_dt), so a particle the solid sweeps over is within
    // half of a two-cell wall of the side it came from, and is pushed out
    // there: no particle tunnels through a moving wall.
    if (solids_.moving()) solids_.set_time(time_ + dt);
    advect(dt);
  }
  {
    Phase ph(ev.migrate);
    dec_.migrate(particles_);
    sort_by_cell();
  }
  time_ += dt;
  last_dt_ = dt;
  ++steps_;
}

StepStats Simulation::stats() const {
  StepStats s;
  // Compensated local sums; the global sum then adds one value per rank.
  CompensatedSum part[5];
  double vmax = 0;
  for (size_t p = 0; p < particles_.size(); ++p) {
    const double m = particles_.mass[p];
    const Vec3& v = particles_.velocity[p];
    const Vec3& x = particles_.position[p];
    part[0].add(m);
    part[1].add(0.5 * m * dot(v, v));
    part[2].add(m * x.x);
    part[3].add(m * x.y);
    part[4].add(m * x.z);
    vmax = std::max(vmax, dot(v, v));
  }
  double acc[5];
  for (int k = 0; k < 5; ++k) acc[k] = part[k].value();
  dec_.sum(acc, 5);
  s.particles = dec_.sum(static_cast<long long>(particles_.size()));
  s.total_mass = acc[0];
  s.kinetic_energy = acc[1];
  s.com = acc[0] > 0 ? Vec3{acc[2] / acc[0], acc[3] / acc[0], acc[4] / acc[0]} : Vec3{};
  s.max_speed = std::sqrt(dec_.max(vmax));
  return s;
}

void Simulation::pressure_field(Field& p) const {
  const double scale = last_dt_ > 0 ? scene_.density / last_dt_ : 0;
  for (size_t n = 0; n < p.size(); ++n) p.data()[n] = q_.data()[n] * scale;
}

void Simulation::divergence_field(Field& div) const {
  pressure_.divergence(u_, phi_, weights_, div, solids_.moving() ? &u_solid_ : nullptr);
}

}  // namespace ghostflip
