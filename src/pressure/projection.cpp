#include "src/pressure/projection.hpp"

#include <limits>
#include <string>

#include "src/transfer/transfer.hpp"

namespace ghostflip::pressure {

using grid::for_each;
using grid::Stagger;

ProjectionStage::ProjectionStage(const Decomposition& dec, int layers, bool write_pressure, bool write_divergence,
                                 bool separating_walls, double separation_head)
    : solver_(dec),
      layers_(layers),
      write_pressure_(write_pressure),
      write_divergence_(write_divergence),
      separating_walls_(separating_walls),
      separation_head_(separation_head) {}

void ProjectionStage::run(stage::FluidState& s) {
  // A wall holds its liquid while it pushes it with more than the
  // hydrostatic head of separation_head cells (q = p dt / rho); the default
  // tenth of a cell is far above the solver's error in q, far below the
  // head of a liquid cell's centre under its surface (half a cell), so a
  // pool's walls hold.
  const double g = core::norm(s.constants.gravity);
  const SeparatingWalls separating{separation_head_ * g * s.constants.grid.dx * s.kick_dt};
  try {
    last_ =
        solver_.project(s.u, s.phi, s.weights, s.q, solid_velocity(s),
                        s.face_density.empty() ? nullptr : &s.face_density, separating_walls_ ? &separating : nullptr);
  } catch (const core::SolverDiverged& e) {
    throw core::SolverDiverged(
        "step " + std::to_string(s.steps + 1) + " (t = " + std::to_string(s.time + s.dt) + " s): " + e.what(),
        e.iterations, e.reason);
  }
  ++solves_;
  iterations_ += last_.iterations;
  separated_ += last_.separated;
  core::Phase ph(extrapolate_);
  // Faces not next to a liquid cell get values extrapolated from the liquid
  // (every particle lies in a liquid cell, so it only samples those). That
  // includes closed faces inside a solid or beyond a wall: only a closed
  // face next to a liquid cell carries the boundary condition u.n = u_s.n.
  // The others at rest are tangential to the wall, where a free-slip wall
  // leaves the liquid's velocity unconstrained; holding them at zero made
  // every particle within half a cell of a wall sample it (and G2P's FLIP
  // update subtract it): a film on a vertical face hung there instead of
  // falling. A moving solid's faces keep its velocity: that is what carries
  // the particles it sweeps (MovingSolidsStage::max_dt, no tunnelling).
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const MacField* u_solid = solid_velocity(s);
  const double dx = s.constants.grid.dx;
  // The liquid cells as bytes (one pass), then per face its two cells by
  // index, and the weights only where the answer depends on them: this pass
  // visits every ghosted face of the box, most of it air (the paper's
  // stirring box: a pool 12 cells deep under 180^3).
  const core::Box3i& cb = s.phi.ghosted();
  std::vector<unsigned char> liquid(s.phi.size());
  for (size_t n = 0; n < liquid.size(); ++n) liquid[n] = s.phi.data()[n] < 0;
  for (int a = 0; a < 3; ++a) {
    Field& ua = s.u[a];
    const core::Box3i& fb = ua.ghosted();
    const long long step = s.phi.stride(a);
    for (int k = fb.lo[2]; k < fb.hi[2]; ++k)
      for (int j = fb.lo[1]; j < fb.hi[1]; ++j) {
        // The row's cells on either side exist when j, k (and j - 1 or
        // k - 1 along a) lie in the cells' box; along x, per face.
        const bool row_h = j >= cb.lo[1] && j < cb.hi[1] && k >= cb.lo[2] && k < cb.hi[2];
        const bool row_l = a == 0 ? row_h
                                  : (a == 1 ? j - 1 >= cb.lo[1] && j - 1 < cb.hi[1] && k >= cb.lo[2] && k < cb.hi[2]
                                            : j >= cb.lo[1] && j < cb.hi[1] && k - 1 >= cb.lo[2] && k - 1 < cb.hi[2]);
        double* u = &ua(fb.lo[0], j, k);
        for (int i = fb.lo[0]; i < fb.hi[0]; ++i, ++u) {
          const bool in_h = row_h && i >= cb.lo[0] && i < cb.hi[0];
          const bool in_l = row_l && (a == 0 ? i - 1 >= cb.lo[0] && i - 1 < cb.hi[0] : i >= cb.lo[0] && i < cb.hi[0]);
          const long long nh = (in_h || in_l) ? s.phi.at(i, j, k) : 0;
          const bool h = in_h && liquid[static_cast<size_t>(nh)];
          const bool l = in_l && liquid[static_cast<size_t>(nh - step)];
          if (!l && !h) {
            // A moving solid's closed faces keep its velocity (u_solid is
            // non-zero only on faces its closed part covers).
            if (u_solid && (*u_solid)[a](i, j, k) != 0 && s.weights(a, i, j, k) <= 0) continue;
            *u = nan;
            continue;
          }
          if (l == h) continue;
          // A cell whose centre is inside a solid is liquid for the pressure
          // alone (LiquidStage::extend_into_solids) and holds no particle.
          // Its partly open face to air has no liquid on it (the open part
          // lies outside the solid, in air); the solve's value there is the
          // cell's pressure over a quarter cell (theta against air),
          // q / (theta dx), whatever the face's open fraction: beside a
          // moving solid 2-6 m/s where the solid moved at 0.01-1.9 m/s (the
          // stirring box), and the particles beside it sampled that. It is
          // extrapolated from the liquid like any air face; the solve's
          // fluxes are unchanged.
          const float w = s.weights(a, i, j, k);
          if (w <= 0 || w >= 1) continue;
          core::Index3 c{i, j, k};
          if (l) c[a] -= 1;
          if (s.solids.solid_distance({(c[0] + 0.5) * dx, (c[1] + 0.5) * dx, (c[2] + 0.5) * dx}) < 0) *u = nan;
        }
      }
  }
  transfer::extrapolate(s.u, layers_, s.dec);
}

std::vector<stage::Column> ProjectionStage::columns() const {
  return {{"pressure_iterations", "its/solve", "", 3, true}, {"separated_faces"}};
}

std::vector<double> ProjectionStage::values(const stage::FluidState&) {
  // Both per solve, over the frame: the separated faces are container-wall
  // faces whose liquid left them (SeparatingWalls).
  const double per = solves_ ? 1.0 / static_cast<double>(solves_) : 0.0;
  const std::vector<double> v = {static_cast<double>(iterations_) * per, static_cast<double>(separated_) * per};
  solves_ = iterations_ = separated_ = 0;
  return v;
}

std::vector<stage::GridOutput> ProjectionStage::grid_outputs(const stage::FluidState& s) const {
  std::vector<stage::GridOutput> out;
  auto cell_field = [&](const char* name, auto&& value) {
    auto o = stage::GridOutput::named("grid", "grid", name);
    o.cells = s.constants.grid.cells;
    o.spacing = s.constants.grid.dx;
    o.owned = s.dec.owned(Stagger::Cell);
    o.values.reserve(static_cast<size_t>(o.owned.volume()));
    for_each(o.owned, [&](int i, int j, int k) { o.values.push_back(value(i, j, k)); });
    out.push_back(std::move(o));
  };
  if (write_pressure_) {
    // p = q rho / kick_dt of the last substep (the interval its impulse spans).
    const double scale = s.kick_dt > 0 ? s.constants.density / s.kick_dt : 0;
    cell_field("pressure", [&](int i, int j, int k) { return s.q(i, j, k) * scale; });
  }
  if (write_divergence_) {
    Field div = s.dec.make_field(Stagger::Cell, 0.0);
    solver_.divergence(s.u, s.phi, s.weights, div, solid_velocity(s), separating_walls_);
    cell_field("divergence", [&](int i, int j, int k) { return div(i, j, k); });
  }
  return out;
}

}  // namespace ghostflip::pressure
