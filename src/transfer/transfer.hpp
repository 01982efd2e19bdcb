#pragma once
// Particle <-> grid transfers: P2G with the particle mass as a factor (paper
// Eq. 10) under a selectable kernel, and G2P with a FLIP/PIC blend.
#include <algorithm>

#include "decomposition/decomposition.hpp"
#include "src/grid/mac.hpp"

namespace ghostflip::transfer {

using decomposition::Decomposition;
using grid::MacField;
using particles::Particles;

/// P2G kernel: trilinear hat, or the paper's W_sharp (Eq. 12).
enum class Kernel { Trilinear, Sharp };

/// Kernel parameters of P2G.
struct P2GKernel {
  Kernel kind = Kernel::Trilinear;
  double h = 0;        ///< W_sharp radius (alpha5 * d0)
  double clamp = 0.1;  ///< W_sharp is evaluated at |r| >= clamp * h
};

/// W_sharp(r, h) = h^2/|r|^2 - 1 for |r| <= h (Eq. 12), with |r| clamped from
/// below at clamp*h so the singularity at r = 0 stays finite (at most 1/clamp^2 - 1).
inline double w_sharp(double r2, double h, double clamp) {
  const double h2 = h * h;
  if (r2 > h2) return 0;
  return h2 / std::max(r2, clamp * clamp * h2) - 1;
}

/// P2G (Eq. 10): u_f = sum_i m_i u_i W(p_i - x_f) / sum_i m_i W(p_i - x_f).
/// `mass` is the per-particle mass used as the factor: the stored mass, or
/// the ghost mass m_G with the ghost-mass stage (stage::FluidState::transfer_masses). On return u holds the velocity
/// where the weight is positive and NaN elsewhere (marking faces without data), and weight the summed weights; both
/// with halos filled. Collective (halo sums).
void particles_to_grid(const Particles& p, const std::vector<double>& mass, const P2GKernel& kernel,
                       const Decomposition& dec, MacField& u, MacField& weight);

/// G2P with FLIP/PIC blend: v = flip*(v + u(x) - u_old(x)) + (1-flip)*u(x). Not collective.
void grid_to_particles(Particles& p, const MacField& u, const MacField& u_old, double flip_ratio, double dx);

/// Extends valid face values (not NaN) into invalid ones, layer by layer, over
/// the ghosted box; faces still invalid after `layers` become 0. The owned
/// values are exact if layers <= halo width. Halos refreshed at the end. Collective.
void extrapolate(MacField& u, int layers, const Decomposition& dec);

}  // namespace ghostflip::transfer
