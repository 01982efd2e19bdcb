#include "src/sheets/ghost_mass.hpp"

#include <algorithm>
#include <cmath>

#include "src/core/events.hpp"
#include "src/particles/neighbour_grid.hpp"

namespace ghostflip {

GhostMass::GhostMass(const Scene& scene, const Decomposition& dec, Particles& p)
    : dec_(dec), radius_(scene.sharp_radius * scene.d0()) {
  slot_ = p.add_attribute("ghost_mass");
  std::copy(p.mass.begin(), p.mass.end(), p.attribute(slot_).begin());
  double local = 0;
  for (double m : p.mass) local += m;
  sigma_target_ = dec.sum(local);  // Eq. 16
}

double GhostMass::run(Particles& p) {
  Phase ph(Events::get().ghost_mass);
  // Eq. 15: rho_G = sum_j W_smooth(p_j - p_i, alpha5 d0), no masses, halo
  // particles included. Each term is summed in fixed point (multiples of
  // 2^-50; at most a few dozen terms in [0, 1]), so rho_G has the same bits
  // whatever order the neighbours come in, hence on any decomposition.
  const Particles halo = dec_.gather_halo_particles(p, radius_);
  std::vector<const Vec3*> pos;
  pos.reserve(p.size() + halo.size());
  for (const Vec3& x : p.position) pos.push_back(&x);
  for (const Vec3& x : halo.position) pos.push_back(&x);
  // Each pair once (the integer sums make the order irrelevant): bucket by
  // bucket, the partners in later slots of the buckets within the radius.
  const NeighbourGrid grid(pos, radius_);
  const size_t own = p.size();
  std::vector<long long> acc(own, 1LL << 50);  // the particle itself: W_smooth(0) = 1
  const double r2 = radius_ * radius_, inv_r2 = 1 / r2;
  const double *X = grid.coordinate(0), *Y = grid.coordinate(1), *Z = grid.coordinate(2);
  std::vector<std::pair<unsigned, unsigned>> runs;
  const NeighbourGrid::Stencil near = grid.stencil(radius_);
  for (size_t c = 0; c < grid.buckets(); ++c) {
    const unsigned b0 = grid.begin(c), b1 = grid.end(c);
    if (b0 == b1) continue;
    runs.clear();
    grid.near_bucket(c, near, [&](unsigned s0, unsigned s1) {
      if (s1 > b0) runs.emplace_back(std::max(s0, b0), s1);
    });
    for (unsigned sa = b0; sa < b1; ++sa) {
      const unsigned ia = grid.index(sa);
      for (const auto& [s0, s1] : runs)
        for (unsigned sb = std::max(s0, sa + 1); sb < s1; ++sb) {
          const double dx = X[sa] - X[sb], dy = Y[sa] - Y[sb], dz = Z[sa] - Z[sb];
          const double d2 = dx * dx + dy * dy + dz * dz;
          if (d2 >= r2) continue;  // W_smooth is 0 at and beyond the radius
          const long long k = static_cast<long long>((1 - d2 * inv_r2) * 0x1p50 + 0.5);
          const unsigned ib = grid.index(sb);
          if (ia < own) acc[ia] += k;
          if (ib < own) acc[ib] += k;
        }
    }
  }
  rho_.resize(own);
  double rho_max = 0;
  for (size_t i = 0; i < own; ++i) {
    rho_[i] = static_cast<double>(acc[i]) * 0x1p-50;
    rho_max = std::max(rho_max, rho_[i]);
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
  for (size_t i = 0; i < p.size(); ++i) {
    scaled[i] = rho_max > 0 ? static_cast<long long>(rho_[i] / rho_max * 0x1p52 + 0.5) : 0;
    words[0] += scaled[i] >> low;
    words[1] += scaled[i] & ((1LL << low) - 1);
  }
  static_assert(bits + 1 - low + 32 < 63 && low + 32 < 63, "both word sums of 2^32 particles fit in 63 bits");
  dec_.sum(words, 2);
  const double total = std::ldexp(static_cast<double>(words[0]), low) + static_cast<double>(words[1]);
  // Eq. 19: m_G = rho_G,scale / sum * sigma_target.
  auto& mg = p.attribute(slot_);
  for (size_t i = 0; i < p.size(); ++i)
    mg[i] = total > 0 ? static_cast<double>(scaled[i]) / total * sigma_target_ : 0.0;
  return rho_max;
}

GhostReport GhostMass::report(const Particles& p) const {
  // Neumaier-compensated local sum: the reported sum checks Eq. 19's
  // normalisation, so its own round-off must stay far below that of m_G.
  const auto& mg = p.attribute(slot_);
  double sum = 0, carry = 0, lo = 1e300, hi = 0;
  for (double m : mg) {
    const double t = sum + m;
    carry += std::abs(sum) >= std::abs(m) ? (sum - t) + m : (m - t) + sum;
    sum = t;
    lo = std::min(lo, m);
    hi = std::max(hi, m);
  }
  return {dec_.sum(sum + carry), dec_.min(lo), dec_.max(hi)};
}

}  // namespace ghostflip
