#include "src/sim/simulation.hpp"

#include <algorithm>
#include <cmath>

#include "src/core/compensated_sum.hpp"
#include "src/core/hash.hpp"
#include "src/flip/stages.hpp"

namespace ghostflip::sim {

using core::Vec3;

namespace {
using core::mix64;
/// The jitter of a particle depends only on (seed, its id), not on which rank seeds it.
double uniform(std::uint64_t seed, std::uint64_t id, int c) {
  return static_cast<double>(mix64(mix64(seed) ^ mix64(id * 3 + c)) >> 11) * 0x1.0p-53;
}

bool in_block(const scene::FluidBlock& b, const Vec3& x) {
  return x.x >= b.lo.x && x.x < b.hi.x && x.y >= b.lo.y && x.y < b.hi.y && x.z >= b.lo.z && x.z < b.hi.z;
}
/// Whether x is in a fluid region, and the region's velocity.
bool in_fluid(const scene::FluidParams& f, const Vec3& x, Vec3& velocity) {
  for (const auto& b : f.blocks)
    if (in_block(b, x)) {
      velocity = b.velocity;
      return true;
    }
  for (const auto& sp : f.spheres)
    if (norm(x - sp.center) < sp.radius) {
      velocity = sp.velocity;
      return true;
    }
  return false;
}
/// The bounding box of the fluid regions (where in_fluid can hold): beside
/// in_fluid, so that a new kind of region gives both.
void fluid_bounds(const scene::FluidParams& f, Vec3& lo, Vec3& hi) {
  lo = {1e300, 1e300, 1e300};
  hi = {-1e300, -1e300, -1e300};
  for (const auto& b : f.blocks)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], b.lo[a]);
      hi[a] = std::max(hi[a], b.hi[a]);
    }
  for (const auto& s : f.spheres)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], s.center[a] - s.radius);
      hi[a] = std::max(hi[a], s.center[a] + s.radius);
    }
}
}  // namespace

Simulation::Simulation(const scene::Scene& scene, const Decomposition& dec, const Registry& registry, Start start)
    : scene_(scene),
      state_(dec, scene.constants, solids::SolidGeometry(scene.solids, scene.grid, scene.has("moving_solids"))) {
  if (start == Start::Seed) seed();
  for (const Entry* e : registry.pipeline(scene)) stages_.push_back(e->make(scene, state_));
  // Substep stages first, per-frame ones after, each group in registry order.
  std::stable_partition(stages_.begin(), stages_.end(),
                        [](const auto& s) { return s->when() == stage::Stage::When::Substep; });
  // G2P right before the advection: one pass does both (AdvectionStage::fuse).
  for (size_t i = 0; i + 1 < stages_.size(); ++i) {
    auto* g2p = dynamic_cast<flip::ToParticlesStage*>(stages_[i].get());
    auto* advection = dynamic_cast<flip::AdvectionStage*>(stages_[i + 1].get());
    if (g2p && advection) advection->fuse(*g2p);
  }
  for (const auto& s : stages_) s->connect(state_);
  // Frame 0 shows the liquid cells too.
  if (auto* liquid = find<flip::LiquidStage>()) liquid->run(state_);
}

std::string Simulation::pipeline() const {
  std::string substep, frame;
  for (const auto& s : stages_) {
    std::string& to = s->when() == stage::Stage::When::Substep ? substep : frame;
    to += (to.empty() ? "" : ", ") + s->describe();
  }
  return "[" + substep + "]" + (frame.empty() ? "" : "; per frame: " + frame);
}

void Simulation::seed() {
  const int ppa = scene_.flip.particles_per_axis;
  const double dx = scene_.grid.dx, d0 = scene_.constants.d0;
  const double m0 = scene_.constants.m0();
  const core::Index3& n = scene_.grid.cells;
  const core::Box3i own = state_.dec.owned(grid::Stagger::Cell);
  particles::Particles& p = state_.particles;
  // The axis gravity mostly acts along (-1: none).
  const Vec3& g = scene_.constants.gravity;
  int gravity_axis = -1;
  for (int a = 0; a < 3; ++a)
    if (std::abs(g[a]) > 0 && (gravity_axis < 0 || std::abs(g[a]) > std::abs(g[gravity_axis]))) gravity_axis = a;
  // The cells that can hold liquid: those within the jitter of the fluid
  // regions' bounding box. The others (7/8 of the reference dam break's
  // box) would only reject each lattice point; the run's start is part of
  // what a user waits for.
  Vec3 lo, hi;
  fluid_bounds(scene_.fluid, lo, hi);
  const double reach = (std::abs(scene_.flip.jitter) + 1) * d0;  // past the largest jitter, with room
  auto may_hold_liquid = [&](int i, int j, int k) {
    const int idx[3] = {i, j, k};
    for (int a = 0; a < 3; ++a)
      if ((idx[a] + 1) * dx + reach < lo[a] || idx[a] * dx - reach > hi[a]) return false;
    return true;
  };
  // Two passes (count, then fill) so the arrays are allocated exactly once:
  // growth by doubling would leave up to half of them unused.
  for (int pass = 0; pass < 2; ++pass) {
    size_t count = 0;
    grid::for_each(own, [&](int i, int j, int k) {
      if (!may_hold_liquid(i, j, k)) return;
      const long long cell = i + static_cast<long long>(n[0]) * (j + static_cast<long long>(n[1]) * k);
      for (int c = 0; c < ppa; ++c)
        for (int b = 0; b < ppa; ++b)
          for (int a = 0; a < ppa; ++a) {
            const std::int64_t id = cell * ppa * ppa * ppa + a + static_cast<std::int64_t>(ppa) * (b + ppa * c);
            const int sub[3] = {a, b, c};
            const int idx[3] = {i, j, k};
            Vec3 x0, x, v;
            for (int ax = 0; ax < 3; ++ax) x0[ax] = idx[ax] * dx + (sub[ax] + 0.5) * d0;
            x = x0;
            for (int ax = 0; ax < 3; ++ax) {
              // No jitter along gravity across the fluid region's boundary:
              // a particle of the outer lattice layer there keeps its
              // lattice coordinate, so a seeded surface normal to gravity is
              // flat. Jitter there roughens it by up to the jitter, and a
              // still tank then moved at 3.5e-2 m/s as the roughness relaxed
              // (24^3, jitter 0.1 d0; tests/scripts/hydrostatic.py). Along
              // the other axes (a dam's front, the walls) the jitter stays:
              // lattice-flat layers there took the 40^3 dam break's surface
              // volume in the splash at 0.6 s from -4.1% to -6.2%.
              Vec3 e{}, u;
              e[ax] = d0;
              if (ax == gravity_axis && (!in_fluid(scene_.fluid, x0 + e, u) || !in_fluid(scene_.fluid, x0 - e, u)))
                continue;
              x[ax] += scene_.flip.jitter * (2 * uniform(scene_.flip.seed, id, ax) - 1) * d0;
            }
            if (!in_fluid(scene_.fluid, x, v) || state_.solids.distance(x) <= 0) continue;
            if (pass == 0)
              ++count;
            else
              p.push_back(x, v, m0, id);
          }
    });
    if (pass == 0) p.reserve(count);
  }
}

double Simulation::stable_dt() const {
  const scene::TimeParams& t = scene_.time;
  double vmax = 0;
  for (const Vec3& v : state_.particles.velocity) vmax = std::max(vmax, dot(v, v));
  vmax = std::sqrt(state_.dec.max(vmax));
  // The distance a particle can cover in the step: (vmax + |g| dt) dt, the
  // speed it starts with and what gravity adds over the step. Its bound at
  // cfl cells, g dt^2 + vmax dt = cfl dx, solved for dt (the root written
  // without cancellation), cfl cells or, sub-cycling the fastest particles
  // (AdvectionStage), substep_cfl. Earlier builds added |g| max_dt to the
  // speed, so a larger max_dt gave a smaller step.
  const double g = norm(scene_.constants.gravity), reach = t.substep_bound() * scene_.grid.dx;
  double dt = t.max_dt;
  if (vmax > 0 || g > 0) dt = std::min(dt, 2 * reach / (vmax + std::sqrt(vmax * vmax + 4 * g * reach)));
  for (const auto& s : stages_) dt = std::min(dt, s->max_dt(state_));
  return dt;
}

void Simulation::step(double dt, bool output_follows) {
  state_.dt = dt;
  // Leapfrog: the velocities live half a substep behind the positions, so
  // a particle starting from rest under a steady acceleration a lands on
  // a t^2 / 2 for any sequence of substeps. A kick of a whole substep from
  // rest (symplectic Euler) runs the liquid ahead by a t dt / 2 per step:
  // Martin & Moyce's column fell 0.04 H below the data at cfl 3 against
  // 0.025 at cfl 1 (docs/accuracy.md).
  if (scene_.time.leapfrog)
    state_.kick_dt = state_.last_dt > 0 ? 0.5 * (state_.last_dt + dt) : 0.5 * dt;
  else
    state_.kick_dt = dt;
  state_.output_follows = output_follows;
  for (const auto& s : stages_) {
    if (s->when() != stage::Stage::When::Substep) continue;
    // A grid left by the stage before serves this one only (FluidState::shared_grid).
    const bool left_before = state_.shared_grid != nullptr;
    s->run(state_);
    if (left_before) state_.shared_grid.reset();
  }
  state_.shared_grid.reset();
  state_.time += dt;
  state_.last_dt = dt;
  ++state_.steps;
}

namespace {
/// A Carry that prefixes every name with a stage's ("volume/psi").
class Scoped : public stage::Carry {
 public:
  Scoped(stage::Carry& to, std::string prefix) : to_(to), prefix_(std::move(prefix)) {}
  void number(const std::string& name, double& v) override { to_.number(prefix_ + name, v); }
  void optional_number(const std::string& name, double& v) override { to_.optional_number(prefix_ + name, v); }
  void count(const std::string& name, long long& v) override { to_.count(prefix_ + name, v); }
  void field(const std::string& name, grid::Field& f) override { to_.field(prefix_ + name, f); }

 private:
  stage::Carry& to_;
  std::string prefix_;
};
}  // namespace

void Simulation::carry(stage::Carry& c) {
  c.number("time", state_.time);
  c.count("steps", state_.steps);
  // A checkpoint written before leapfrog lacks it: the restart's first kick
  // is then half a substep, as at a start.
  c.optional_number("last_dt", state_.last_dt);
  c.field("q", state_.q);
  for (const auto& s : stages_) {
    Scoped scoped(c, s->name() + "/");
    s->carry(scoped, state_);
  }
}

void Simulation::restored() {
  if (state_.solids.moving()) {
    // Where the last substep's advection left them (AdvectionStage::run).
    state_.solids.set_time(state_.time);
    state_.weights = solids::compute_face_weights(state_.solids, state_.dec);
  }
  if (auto* liquid = find<flip::LiquidStage>()) liquid->run(state_);
}

namespace {
/// A Carry that keeps what it is given: numbers, and copies of the fields.
class Keep : public stage::Carry {
 public:
  void number(const std::string& name, double& v) override { numbers_.emplace_back(name, v); }
  void count(const std::string& name, long long& v) override { counts_.emplace_back(name, v); }
  void field(const std::string& name, grid::Field& f) override { fields_.emplace_back(name, f); }
  std::vector<std::pair<std::string, double>> numbers_;
  std::vector<std::pair<std::string, long long>> counts_;
  std::vector<std::pair<std::string, grid::Field>> fields_;
};
/// A Carry that gives back what a Keep kept, in the same order, the fields
/// remapped from the old split to the new.
class Give : public stage::Carry {
 public:
  Give(Keep& k, const Decomposition& from, const Decomposition& to) : k_(k), from_(from), to_(to) {}
  void number(const std::string& name, double& v) override { v = next(k_.numbers_, n_, name); }
  void count(const std::string& name, long long& v) override { v = next(k_.counts_, c_, name); }
  void field(const std::string& name, grid::Field& f) override {
    if (f_ >= k_.fields_.size() || k_.fields_[f_].first != name)
      throw std::logic_error("rebalance: the stages carry other fields than before (" + name + ")");
    to_.remap(from_, k_.fields_[f_].second, f);
    k_.fields_[f_++].second = grid::Field();  // freed as soon as it is placed
  }

 private:
  template <class T>
  static T next(const std::vector<std::pair<std::string, T>>& v, size_t& at, const std::string& name) {
    if (at >= v.size() || v[at].first != name)
      throw std::logic_error("rebalance: the stages carry other values than before (" + name + ")");
    return v[at++].second;
  }
  Keep& k_;
  const Decomposition& from_;
  const Decomposition& to_;
  size_t n_ = 0, c_ = 0, f_ = 0;
};
}  // namespace

std::unique_ptr<Simulation> Simulation::moved(std::unique_ptr<Simulation> from, const Decomposition& to,
                                              const Registry& registry) {
  const Decomposition& old = from->state_.dec;
  const scene::Scene& scene = from->scene_;
  Keep kept;
  from->carry(kept);
  particles::Particles p = std::move(from->state_.particles);
  from.reset();
  to.migrate_far(p);
  auto sim = std::make_unique<Simulation>(scene, to, registry, Start::Restore);
  particles::Particles& q = sim->state_.particles;
  // The same stages add the same attributes; they are moved by name.
  if (q.attribute_count() != p.attribute_count())
    throw std::logic_error("rebalance: the stages add other particle attributes than before");
  q.position = std::move(p.position);
  q.velocity = std::move(p.velocity);
  q.mass = std::move(p.mass);
  q.id = std::move(p.id);
  for (size_t k = 0; k < q.attribute_count(); ++k)
    std::swap(q[q.find(q.attribute_name(k))], p[p.require(q.attribute_name(k))]);
  Give give(kept, old, to);
  sim->carry(give);
  sim->restored();
  return sim;
}

decomposition::Imbalance Simulation::imbalance() const {
  return decomposition::imbalance(state_.dec, decomposition::load_of(state_.particles, state_.phi));
}

void Simulation::frame() {
  for (const auto& s : stages_)
    if (s->when() == stage::Stage::When::Frame) s->run(state_);
}

StepStats Simulation::stats() const {
  StepStats s;
  const particles::Particles& p = state_.particles;
  // Compensated local sums; the global sum then adds one value per rank.
  core::CompensatedSum part[5];
  double vmax = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const double m = p.mass[i];
    const Vec3& v = p.velocity[i];
    const Vec3& x = p.position[i];
    part[0].add(m);
    part[1].add(0.5 * m * dot(v, v));
    part[2].add(m * x.x);
    part[3].add(m * x.y);
    part[4].add(m * x.z);
    vmax = std::max(vmax, dot(v, v));
  }
  double acc[5];
  for (int k = 0; k < 5; ++k) acc[k] = part[k].value();
  state_.dec.sum(acc, 5);
  s.particles = state_.dec.sum(static_cast<long long>(p.size()));
  s.total_mass = acc[0];
  s.kinetic_energy = acc[1];
  s.com = acc[0] > 0 ? Vec3{acc[2] / acc[0], acc[3] / acc[0], acc[4] / acc[0]} : Vec3{};
  s.max_speed = std::sqrt(state_.dec.max(vmax));
  return s;
}

}  // namespace ghostflip::sim
