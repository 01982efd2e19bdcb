#pragma once
// Pressure projection: one assembled SPD matrix over the liquid cells only,
// variational solid weights (Batty et al. 2007) and the ghost-fluid free
// surface (Gibou et al. 2002; Enright et al. 2003), solved by PETSc KSP under
// the options prefix "pressure_".
#include <petscksp.h>

#include <stdexcept>
#include <string>

#include "decomposition/decomposition.hpp"
#include "src/grid/mac.hpp"
#include "src/solids/solids.hpp"

namespace ghostflip {

/// A pressure solve that did not converge: the run must stop (exit status 3).
class SolverDiverged : public std::runtime_error {
 public:
  SolverDiverged(const std::string& what, int its, int why) : std::runtime_error(what), iterations(its), reason(why) {}
  int iterations, reason;
};

struct ProjectionStats {
  int iterations = 0;
  long long unknowns = 0;  ///< global liquid cells
  double residual = 0;
  bool singular = false;  ///< no free surface: constant null space removed
};

class PressureSolver {
 public:
  /// Collective. Creates the KSP (CG by default) with prefix "pressure_"; the
  /// command line options are applied by KSPSetFromOptions.
  /// -pressure_theta_min (default 0.01) clamps the ghost-fluid fraction.
  explicit PressureSolver(const Decomposition& dec);
  ~PressureSolver();
  PressureSolver(const PressureSolver&) = delete;
  PressureSolver& operator=(const PressureSolver&) = delete;

  /// Makes u divergence free in the liquid cells (phi < 0). phi: liquid
  /// signed distance at cell centres with halos filled; weights: open face
  /// fractions. q (cell field) holds the scaled pressure p*dt/rho: its old
  /// value is the initial guess (warm start), its new one is written with
  /// halos filled. On return faces adjacent to a liquid cell carry the
  /// projected velocity, other faces are NaN when `mark_invalid` is set.
  /// u_solid (moving solids): the solid's velocity component on each face,
  /// the flux through a face's closed part (u . n = u_solid . n) and the
  /// velocity of closed faces; null for static solids.
  /// Throws SolverDiverged. Collective.
  ProjectionStats project(MacField& u, const Field& phi, const FaceWeights& weights, Field& q,
                          const MacField* u_solid = nullptr);

  /// Discrete divergence (1/s) of u in each owned liquid cell, 0 elsewhere.
  void divergence(const MacField& u, const Field& phi, const FaceWeights& weights, Field& div,
                  const MacField* u_solid = nullptr) const;

 private:
  void create_ksp();
  void setup_geometric_mg();
  const Decomposition& dec_;
  PetscReal theta_min_ = 1e-2;
  KSP ksp_ = nullptr;
  bool full_box_ = false;  ///< every owned cell is a row (geometric multigrid)
  DM mg_dm_ = nullptr;     ///< width-1 cell DMDA giving PCMG its hierarchy
};

}  // namespace ghostflip
