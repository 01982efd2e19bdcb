#include "src/ghost_mass/ghost_mass.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "src/core/compensated_sum.hpp"
#include "src/ghost_mass/density.hpp"
#include "src/particles/neighbour_grid.hpp"

namespace ghostflip::ghost_mass {

using core::Vec3;
using particles::NeighbourGrid;

GhostMassParams parse_ghost_mass(const config::Table* t) {
  GhostMassParams q;
  if (!t) return q;
  q.pressure = t->boolean("pressure", q.pressure,
                          "the ghost density reaches the pressure (Eq. 11): the projection weighs each face by rho0 / "
                          "rho_G (docs/ghost-mass.md)");
  return q;
}

GhostMass::GhostMass(double radius, const Decomposition& dec, Particles& p) : dec_(dec), radius_(radius) {
  attribute_ = p.add("ghost_mass");
  std::copy(p.mass.begin(), p.mass.end(), p[attribute_].begin());
  core::CompensatedSum local;
  for (double m : p.mass) local.add(m);
  sigma_target_ = dec.sum(local.value());  // Eq. 16
}

double GhostMass::pass(Particles& p, const NeighbourGrid* given, double reach) {
  core::Phase ph(event_);
  // Eq. 15: rho_G = sum_j W_smooth(p_j - p_i, alpha5 d0), no masses, halo
  // particles included. Each term is summed in fixed point (multiples of
  // 2^-50; at most a few dozen terms in [0, 1]), so rho_G has the same bits
  // whatever order the neighbours come in, hence on any decomposition, and
  // over any grid that holds every point within the radius.
  rho_.resize(p.size());
  double rho_max = 0;
  if (given && given->size() < p.size()) throw std::logic_error("ghost mass: the grid given holds fewer points than p");
  // The same on every rank (the halo gather below is collective): the grid
  // is given on all ranks or on none (SheetStage::pass decides by global
  // counts), and the sizes are parameters.
  if (given && given->cell() >= 2 * radius_ && reach >= radius_) {
    rho_max = ghost_densities(*given, p.size(), radius_, rho_);
  } else {
    const Particles halo = dec_.gather_halo_particles(p, radius_);
    std::vector<const Vec3*> pos;
    pos.reserve(p.size() + halo.size());
    for (const Vec3& x : p.position) pos.push_back(&x);
    for (const Vec3& x : halo.position) pos.push_back(&x);
    const NeighbourGrid grid(pos, 2 * radius_);
    rho_max = ghost_densities(grid, p.size(), radius_, rho_);
  }
  // Eq. 17: scale by the global maximum.
  rho_max = dec_.max(rho_max);
  // Eq. 18: the sum of the scaled values, in fixed point as well: each value
  // in (0, 1] becomes an integer k_i = round(value 2^52), i.e. it is rounded
  // to double precision relative to the largest one, and the k_i are summed
  // exactly, split in a high and a low 30-bit word so that one 64-bit sum
  // reduction of two words holds any count below 2^32 particles. Integer
  // sums do not depend on the order of the terms, so the sum, hence every
  // m_G, is the same on any number of ranks, and sum m_G = sigma_target up to
  // the rounding of the final division and product (~1e-16 relative each).
  constexpr int bits = 52, low = 30;
  std::vector<long long> scaled(p.size());
  long long words[2] = {0, 0};
  const double to_bits = std::ldexp(1.0, bits);  // a power of two: the product is exact, as ldexp is
  for (size_t i = 0; i < p.size(); ++i) {
    // NOLINTNEXTLINE(bugprone-incorrect-roundings): the value is >= 0, so + 1/2 and truncation round to nearest
    scaled[i] = rho_max > 0 ? static_cast<long long>(rho_[i] / rho_max * to_bits + 0.5) : 0;
    words[0] += scaled[i] >> low;
    words[1] += scaled[i] & ((1LL << low) - 1);
  }
  static_assert(bits + 1 - low + 32 < 63 && low + 32 < 63, "both word sums of 2^32 particles fit in 63 bits");
  dec_.sum(words, 2);
  const double total = std::ldexp(static_cast<double>(words[0]), low) + static_cast<double>(words[1]);
  // Eq. 19: m_G = rho_G,scale / sum * sigma_target.
  auto& mg = p[attribute_];
  for (size_t i = 0; i < p.size(); ++i)
    mg[i] = total > 0 ? static_cast<double>(scaled[i]) / total * sigma_target_ : 0.0;
  return rho_max;
}

GhostReport GhostMass::report(const Particles& p) const {
  // Compensated local sum: the reported sum checks Eq. 19's normalisation,
  // so its own round-off must stay far below that of m_G.
  core::CompensatedSum sum;
  double lo = 1e300, hi = 0;
  for (double m : p[attribute_]) {
    sum.add(m);
    lo = std::min(lo, m);
    hi = std::max(hi, m);
  }
  return {dec_.sum(sum.value()), dec_.min(lo), dec_.max(hi)};
}

std::string GhostMass::describe() const {
  char b[128];
  std::snprintf(b, sizeof b, "ghost mass (alpha5 d0 %g m, sigma_target %.9g kg)", radius_, sigma_target_);
  return b;
}

std::vector<stage::Column> GhostMass::columns() const {
  return {{"ghost_mass_sum"}, {"ghost_mass_min"}, {"ghost_mass_max"}};
}

std::vector<double> GhostMass::values(const stage::FluidState& s) {
  const GhostReport g = report(s.particles);
  return {g.sum, g.min, g.max};
}

}  // namespace ghostflip::ghost_mass
