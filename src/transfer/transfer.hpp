#pragma once
// Particle <-> grid transfers: P2G with the particle mass as a factor (paper
// Eq. 10) under a selectable kernel, and G2P with a FLIP/PIC blend. The
// per-rank arithmetic is in kernels.hpp, without ranks; this file adds the
// halo sums.
#include "decomposition/decomposition.hpp"
#include "src/grid/mac.hpp"
#include "src/transfer/kernels.hpp"

namespace ghostflip::transfer {

using decomposition::Decomposition;
using grid::MacField;
using particles::Particles;

/// P2G (Eq. 10): u_f = sum_i m_i u_i W(p_i - x_f) / sum_i m_i W(p_i - x_f).
/// `mass` is the per-particle mass used as the factor: the stored mass, or
/// the ghost mass m_G with the ghost-mass stage (stage::FluidState::transfer_masses). On return u holds the velocity
/// where the weight is positive and NaN elsewhere (marking faces without data), and weight the summed weights; both
/// with halos filled. Collective (halo sums).
void particles_to_grid(const Particles& p, const std::vector<double>& mass, const P2GKernel& kernel,
                       const Decomposition& dec, MacField& u, MacField& weight);

/// Extends valid face values (not NaN) into invalid ones, layer by layer, over
/// the ghosted box; faces still invalid after `layers` become 0. The owned
/// values are exact if layers <= halo width. Halos refreshed at the end. Collective.
void extrapolate(MacField& u, int layers, const Decomposition& dec);

}  // namespace ghostflip::transfer
