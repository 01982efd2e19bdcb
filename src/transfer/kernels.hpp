#pragma once
// The per-rank arithmetic of the transfers and of the advection, on one
// rank's particles and ghosted fields, with no ranks, MPI or PETSc: the CPU
// path calls these (transfer.hpp adds the halo sums, flip/stages.cpp the
// solids), and the GPU kernels (src/gpu/) are checked against them by a
// program that runs where neither MPI nor PETSc is installed.
#include <algorithm>
#include <vector>

#include "src/grid/mac.hpp"
#include "src/particles/particles.hpp"

namespace ghostflip::transfer {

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

/// Deposits of particles n0 .. n1 - 1 into the face field of axis a
/// (Eq. 10's numerator and denominator before the division): mom += m_i
/// u_i,a W and wsum += m_i W with the trilinear hat, over the samples in the
/// field's ghosted box. mass: the stored or the ghost mass.
void deposit_trilinear(const Particles& p, size_t n0, size_t n1, const std::vector<double>& mass, int a, double inv_dx,
                       grid::Field& mom, grid::Field& wsum);
/// deposit_trilinear for the three axes in one pass over the particles:
/// along each axis c the offset-0 and offset-1/2 stencils serve the three
/// face fields (grid::mac_stencil's sharing), so six floors where three
/// passes take nine, and each particle's position, mass and velocity are
/// read once. Each face gets the same additions in the same order as from
/// the three calls, so the sums are the same bit for bit. The fields must be
/// a MAC grid's (Decomposition::make_mac; else std::logic_error).
void deposit_trilinear_mac(const Particles& p, const std::vector<double>& mass, double inv_dx, MacField& mom,
                           MacField& wsum);
/// The same with W_sharp (Eq. 12) of radius k.h.
void deposit_sharp(const Particles& p, size_t n0, size_t n1, const std::vector<double>& mass, int a, double dx,
                   const P2GKernel& k, grid::Field& mom, grid::Field& wsum);

/// The FLIP/PIC blend of G2P at one particle: v = flip*(v + u - u_old) + (1-flip)*u.
inline core::Vec3 flip_blend(const core::Vec3& v, const core::Vec3& u, const core::Vec3& u_old, double flip_ratio) {
  return flip_ratio * (v + u - u_old) + (1 - flip_ratio) * u;
}

/// G2P with FLIP/PIC blend: v = flip*(v + u(x) - u_old(x)) + (1-flip)*u(x). Not collective.
void grid_to_particles(Particles& p, const MacField& u, const MacField& u_old, double flip_ratio, double dx);

/// One RK2 (midpoint) step through the grid velocity u, as the advection
/// takes it before the solids: xm = x0 + dt/2 u(x0), x1 = x0 + dt u(xm).
inline void rk2_midpoint(const MacField& u, const core::Vec3& x0, double dt, double inv_dx, core::Vec3& xm,
                         core::Vec3& x1) {
  xm = x0 + (0.5 * dt) * interpolate(u, x0, inv_dx);
  x1 = x0 + dt * interpolate(u, xm, inv_dx);
}

/// G2P's blend of v and rk2_midpoint in one: u(x0), which both need, from
/// one stencil per axis (interpolate_pair's u and u_old). The same values,
/// bit for bit, as grid_to_particles and then rk2_midpoint.
inline void g2p_rk2_midpoint(const MacField& u, const MacField& u_old, double flip_ratio, const core::Vec3& x0,
                             double dt, double inv_dx, core::Vec3& v, core::Vec3& xm, core::Vec3& x1) {
  core::Vec3 un, uo;
  grid::interpolate_pair(u, u_old, x0, inv_dx, un, uo);
  v = flip_blend(v, un, uo, flip_ratio);
  xm = x0 + (0.5 * dt) * un;
  x1 = x0 + dt * interpolate(u, xm, inv_dx);
}

}  // namespace ghostflip::transfer
