#include "src/pressure/pressure.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include "src/core/events.hpp"
#include "src/core/petsc_check.hpp"

namespace ghostflip {

PressureSolver::PressureSolver(const Decomposition& dec) : dec_(dec) {
  // -pressure_theta_min: smallest ghost-fluid fraction (see theta() below).
  PetscBool set = PETSC_FALSE;
  GF_PETSC(PetscOptionsGetReal(nullptr, "pressure_", "-theta_min", &theta_min_, &set));
  if (set && !(theta_min_ > 0 && theta_min_ <= 1))
    throw SceneError("option -pressure_theta_min: expected a number in (0, 1], got " + std::to_string(theta_min_));
  // Default: block Jacobi over ranks with ICC(0) in each block, the fastest
  // per solve in scripts/bench (docs/performance.md). Set through the options
  // database so that -pressure_sub_pc_type and friends still override it.
  GF_PETSC(PetscOptionsHasName(nullptr, "pressure_", "-sub_pc_type", &set));
  if (!set) GF_PETSC(PetscOptionsSetValue(nullptr, "-pressure_sub_pc_type", "icc"));
  char type[64] = "";
  GF_PETSC(PetscOptionsGetString(nullptr, "pressure_", "-pc_type", type, sizeof type, &set));
  if (set && std::string(type) == PCMG) setup_geometric_mg();
  create_ksp();
}

void PressureSolver::setup_geometric_mg() {
  // Geometric multigrid on the DMDA hierarchy (PCMG with Galerkin coarse
  // operators, in the spirit of McAdams et al. 2010): PCMG needs the
  // operator in the DMDA's layout, so in this mode every owned cell is a row
  // (cells off the liquid get identity rows) and a width-1 cell DMDA with the
  // solver's ownership ranges provides DMCoarsen and the interpolation.
  // Cell-centred grids coarsen by 2 with piecewise-constant (Q0) transfer.
  full_box_ = true;
  DM cell = dec_.dm(Stagger::Cell);
  PetscInt m, nn, p;
  GF_PETSC(DMDAGetInfo(cell, nullptr, nullptr, nullptr, nullptr, &m, &nn, &p, nullptr, nullptr, nullptr, nullptr,
                       nullptr, nullptr));
  const PetscInt* r[3];
  GF_PETSC(DMDAGetOwnershipRanges(cell, &r[0], &r[1], &r[2]));
  const Index3& n = dec_.geometry().cells;
  GF_PETSC(DMDACreate3d(dec_.comm(), DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DMDA_STENCIL_STAR, n[0],
                        n[1], n[2], m, nn, p, 1, 1, r[0], r[1], r[2], &mg_dm_));
  GF_PETSC(DMSetUp(mg_dm_));
  GF_PETSC(DMDASetInterpolationType(mg_dm_, DMDA_Q0));
  // Levels: halve while every extent (global and per rank) stays even and
  // the coarse blocks keep at least 2 cells per rank and axis.
  int levels = 1;
  std::array<std::vector<int>, 3> ext;
  const PetscInt procs[3] = {m, nn, p};
  for (int a = 0; a < 3; ++a) ext[a].assign(r[a], r[a] + procs[a]);
  for (;;) {
    bool ok = levels < 8;
    for (int a = 0; a < 3 && ok; ++a)
      for (int e : ext[a]) ok = ok && e % 2 == 0 && e / 2 >= 2;
    if (!ok) break;
    for (auto& v : ext)
      for (int& e : v) e /= 2;
    ++levels;
  }
  PetscBool set = PETSC_FALSE;
  GF_PETSC(PetscOptionsHasName(nullptr, "pressure_", "-pc_mg_levels", &set));
  if (!set) GF_PETSC(PetscOptionsSetValue(nullptr, "-pressure_pc_mg_levels", std::to_string(levels).c_str()));
  GF_PETSC(PetscOptionsHasName(nullptr, "pressure_", "-pc_mg_galerkin", &set));
  if (!set) GF_PETSC(PetscOptionsSetValue(nullptr, "-pressure_pc_mg_galerkin", "both"));
}

void PressureSolver::create_ksp() {
  if (ksp_) GF_PETSC(KSPDestroy(&ksp_));
  GF_PETSC(KSPCreate(dec_.comm(), &ksp_));
  GF_PETSC(KSPSetOptionsPrefix(ksp_, "pressure_"));
  GF_PETSC(KSPSetType(ksp_, KSPCG));
  PC pc;
  GF_PETSC(KSPGetPC(ksp_, &pc));
  // Default preconditioner: see docs/performance.md (pressure preconditioners).
  GF_PETSC(PCSetType(pc, PCBJACOBI));
  GF_PETSC(KSPSetTolerances(ksp_, 1e-6, 1e-30, PETSC_DEFAULT, 1000));
  GF_PETSC(KSPSetInitialGuessNonzero(ksp_, PETSC_TRUE));
  GF_PETSC(KSPSetNormType(ksp_, KSP_NORM_UNPRECONDITIONED));
  if (mg_dm_) {
    GF_PETSC(KSPSetDM(ksp_, mg_dm_));
    GF_PETSC(KSPSetDMActive(ksp_, PETSC_FALSE));  // the operator is ours; the DM gives the hierarchy
  }
  GF_PETSC(KSPSetFromOptions(ksp_));
}

PressureSolver::~PressureSolver() {
  if (ksp_) KSPDestroy(&ksp_);
  if (mg_dm_) DMDestroy(&mg_dm_);
}

namespace {
/// The flux (per unit area) through a face with open fraction w: the
/// fluid's over the open part, the solid's (u_solid . n) over the rest.
inline double face_flux(double w, double u, double u_solid) {
  return w * u + (1 - w) * u_solid;
}

/// Ghost-fluid fraction: where between a liquid centre and an air centre the
/// surface lies, from the air cell's interface distance d (section 4 of the
/// paper: the surface is d from the air centre, so theta = 1 - d/dx),
/// clamped away from 0 to keep the matrix well conditioned.
inline double theta(double d_air, double dx, double theta_min) {
  return std::clamp(1.0 - d_air / dx, theta_min, 1.0);
}
}  // namespace

ProjectionStats PressureSolver::project(MacField& u, const Field& phi, const FaceWeights& w, Field& q,
                                        const MacField* u_solid) {
  const Box3i own = dec_.owned(Stagger::Cell);
  const Index3& n = dec_.geometry().cells;
  const double dx = dec_.geometry().dx;
  ProjectionStats st;
  auto build = std::make_unique<Phase>(Events::get().pressure_build);

  // 1. Number the owned liquid cells that have an open face (a cell sealed in
  //    a solid has no equation); share the numbers with the neighbours. The
  //    test is made once per cell, over the owned cells and the ring of ghost
  //    cells the stencil reaches.
  BasicField<char> unknown = dec_.make_field<char>(Stagger::Cell, 0);
  {
    Box3i ring = own;
    for (int a = 0; a < 3; ++a) {
      ring.lo[a] = std::max(ring.lo[a] - 1, 0);
      ring.hi[a] = std::min(ring.hi[a] + 1, n[a]);
    }
    for_each(ring, [&](int i, int j, int k) {
      if (phi(i, j, k) >= 0) return;
      for (int a = 0; a < 3; ++a) {
        Index3 hi{i, j, k};
        hi[a] += 1;
        if (w(a, i, j, k) > 0 || w(a, hi[0], hi[1], hi[2]) > 0) {
          unknown(i, j, k) = 1;
          return;
        }
      }
    });
  }
  auto is_unknown = [&](int i, int j, int k) { return unknown(i, j, k) != 0; };
  // index: the matrix row of a cell (-1: none). Liquid-only numbering by
  // default; every owned cell in DMDA order for geometric multigrid.
  Field index = dec_.make_field(Stagger::Cell, -1.0);
  long long liquid = 0;
  for_each(own, [&](int i, int j, int k) { liquid += is_unknown(i, j, k); });
  st.unknowns = dec_.sum(liquid);
  if (st.unknowns == 0) {  // no liquid cell: nothing to project
    q.fill(0);
    return st;
  }
  const long long local = full_box_ ? own.volume() : liquid;
  const long long rows = dec_.sum(local);
  {
    long long next = dec_.exscan(local);
    for_each(own, [&](int i, int j, int k) {
      if (full_box_ || is_unknown(i, j, k)) index(i, j, k) = static_cast<double>(next++);
    });
  }
  dec_.fill_halo(index);

  // Faces of cell (i,j,k): for axis a the low face is (i,j,k) and the high
  // face (i,j,k)+e_a in the face field of axis a.
  auto for_faces = [&](int i, int j, int k, auto&& f) {
    for (int a = 0; a < 3; ++a) {
      Index3 lo{i, j, k}, hi{i, j, k}, nb_lo{i, j, k}, nb_hi{i, j, k};
      hi[a] += 1;
      nb_lo[a] -= 1;
      nb_hi[a] += 1;
      f(a, lo, nb_lo, -1.0);
      f(a, hi, nb_hi, +1.0);
    }
  };
  auto in_domain = [&](const Index3& c) {
    return c[0] >= 0 && c[0] < n[0] && c[1] >= 0 && c[1] < n[1] && c[2] >= 0 && c[2] < n[2];
  };

  // 2. Assemble A q = b with A_ii = sum_f w_f (+ w_f/theta to air), A_ij = -w_f,
  //    b_i = -dx * sum_f (w_f u_f + (1 - w_f) u_solid,f) . n_out (static solids: u_solid = 0).
  std::vector<PetscInt> d_nnz(local, 1), o_nnz(local, 0);
  long long surface_faces = 0;
  {
    long long r = 0;
    for_each(own, [&](int i, int j, int k) {
      if (index(i, j, k) < 0) return;
      if (!is_unknown(i, j, k)) {  // identity row (geometric multigrid layout)
        ++r;
        return;
      }
      for_faces(i, j, k, [&](int a, const Index3& f, const Index3& nb, double) {
        if (w(a, f[0], f[1], f[2]) <= 0 || !in_domain(nb)) return;
        if (is_unknown(nb[0], nb[1], nb[2])) {
          if (own.contains(nb[0], nb[1], nb[2]))
            ++d_nnz[r];
          else
            ++o_nnz[r];
        } else {
          ++surface_faces;
        }
      });
      ++r;
    });
  }
  st.singular = dec_.sum(surface_faces) == 0;

  Mat A;
  Vec b, x;
  GF_PETSC(MatCreateAIJ(dec_.comm(), local, local, rows, rows, 0, d_nnz.data(), 0, o_nnz.data(), &A));
  GF_PETSC(MatSetOption(A, MAT_SPD, PETSC_TRUE));
  GF_PETSC(MatCreateVecs(A, &x, &b));
  {
    PetscScalar* bb;
    PetscScalar* xx;
    GF_PETSC(VecGetArray(b, &bb));
    GF_PETSC(VecGetArray(x, &xx));
    long long r = 0;
    PetscInt cols[7];
    PetscScalar vals[7];
    for_each(own, [&](int i, int j, int k) {
      if (index(i, j, k) < 0) return;
      const PetscInt row = static_cast<PetscInt>(index(i, j, k));
      if (!is_unknown(i, j, k)) {
        const PetscScalar one = 1.0;
        GF_PETSC(MatSetValues(A, 1, &row, 1, &row, &one, INSERT_VALUES));
        bb[r] = 0;
        xx[r] = 0;
        ++r;
        return;
      }
      int nc = 1;
      double diag = 0, div = 0;
      for_faces(i, j, k, [&](int a, const Index3& f, const Index3& nb, double sign) {
        // The flux through the face (face_flux); a closed face (wf = 0) has
        // no fluid velocity to read.
        const double wf = w(a, f[0], f[1], f[2]);
        const double us = u_solid ? (*u_solid)[a](f[0], f[1], f[2]) : 0.0;
        div += sign * face_flux(wf, wf > 0 ? u[a](f[0], f[1], f[2]) : 0.0, us);
        if (wf <= 0) return;
        if (!in_domain(nb)) return;
        if (is_unknown(nb[0], nb[1], nb[2])) {
          diag += wf;
          cols[nc] = static_cast<PetscInt>(index(nb[0], nb[1], nb[2]));
          vals[nc++] = -wf;
        } else {
          diag += wf / theta(phi(nb[0], nb[1], nb[2]), dx, theta_min_);
        }
      });
      cols[0] = row;
      vals[0] = diag;
      GF_PETSC(MatSetValues(A, 1, &row, nc, cols, vals, INSERT_VALUES));
      bb[r] = -dx * div;
      xx[r] = q(i, j, k);  // warm start from the last solve
      ++r;
    });
    GF_PETSC(VecRestoreArray(b, &bb));
    GF_PETSC(VecRestoreArray(x, &xx));
  }
  GF_PETSC(MatAssemblyBegin(A, MAT_FINAL_ASSEMBLY));
  GF_PETSC(MatAssemblyEnd(A, MAT_FINAL_ASSEMBLY));
  if (st.singular) {
    // Constant pressure over the liquid: the constant vector, or in the
    // multigrid layout the indicator of the liquid rows.
    MatNullSpace ns;
    if (full_box_) {
      Vec z;
      GF_PETSC(VecDuplicate(x, &z));
      PetscScalar* zz;
      GF_PETSC(VecGetArray(z, &zz));
      long long r = 0;
      for_each(own, [&](int i, int j, int k) { zz[r++] = is_unknown(i, j, k) ? 1.0 : 0.0; });
      GF_PETSC(VecRestoreArray(z, &zz));
      GF_PETSC(VecNormalize(z, nullptr));
      GF_PETSC(MatNullSpaceCreate(dec_.comm(), PETSC_FALSE, 1, &z, &ns));
      GF_PETSC(VecDestroy(&z));
    } else {
      GF_PETSC(MatNullSpaceCreate(dec_.comm(), PETSC_TRUE, 0, nullptr, &ns));
    }
    GF_PETSC(MatSetNullSpace(A, ns));
    GF_PETSC(MatNullSpaceRemove(ns, b));
    GF_PETSC(MatNullSpaceDestroy(&ns));
  }

  build.reset();
  // 3. Solve; a solve that did not converge stops the run. The liquid cells
  //    change from step to step, and neither a KSP nor the multigrid levels
  //    inside its PC can change sizes (KSPReset does not clear GAMG's levels
  //    in PETSc 3.18): a new KSP, configured from the options again.
  if (!ksp_) create_ksp();  // destroyed after each solve (below) to free its factor until the next
  auto solve = std::make_unique<Phase>(Events::get().pressure_solve);
  GF_PETSC(KSPSetOperators(ksp_, A, A));
  GF_PETSC(KSPSolve(ksp_, b, x));
  KSPConvergedReason reason;
  PetscInt its;
  GF_PETSC(KSPGetConvergedReason(ksp_, &reason));
  GF_PETSC(KSPGetIterationNumber(ksp_, &its));
  GF_PETSC(KSPGetResidualNorm(ksp_, &st.residual));
  st.iterations = static_cast<int>(its);
  if (reason < 0) {
    KSPDestroy(&ksp_);
    MatDestroy(&A);
    VecDestroy(&b);
    VecDestroy(&x);
    throw SolverDiverged(std::string("pressure solve did not converge: ") + KSPConvergedReasons[reason] + " after " +
                             std::to_string(its) + " iterations",
                         st.iterations, static_cast<int>(reason));
  }

  // 4. q into the cell field (air cells 0), then the pressure gradient.
  q.fill(0);
  {
    const PetscScalar* xx;
    GF_PETSC(VecGetArrayRead(x, &xx));
    long long r = 0;
    for_each(own, [&](int i, int j, int k) {
      if (index(i, j, k) < 0) return;
      const double v = xx[r++];
      if (is_unknown(i, j, k)) q(i, j, k) = v;
    });
    GF_PETSC(VecRestoreArrayRead(x, &xx));
  }
  MatDestroy(&A);
  VecDestroy(&b);
  VecDestroy(&x);
  // The KSP holds the matrix and its preconditioner (for ICC a factored copy):
  // free them now rather than through the rest of the step, which would add
  // them to the step's memory peak.
  GF_PETSC(KSPDestroy(&ksp_));
  dec_.fill_halo(q);

  // 5. u -= grad q on every open face next to a liquid cell; a face between
  //    liquid and air uses the ghost-fluid pressure q_air = q_liq (theta-1)/theta.
  for (int a = 0; a < 3; ++a) {
    Field& ua = u[a];
    for_each(ua.ghosted(), [&](int i, int j, int k) {
      const double wf = w(a, i, j, k);
      if (wf <= 0) {
        ua(i, j, k) = u_solid ? (*u_solid)[a](i, j, k) : 0.0;  // closed face: the solid's velocity
        return;
      }
      Index3 lo{i, j, k}, hi{i, j, k};
      lo[a] -= 1;
      const bool lo_ok = phi.ghosted().contains(lo[0], lo[1], lo[2]);
      const bool hi_ok = phi.ghosted().contains(hi[0], hi[1], hi[2]);
      const double phl = lo_ok ? phi(lo[0], lo[1], lo[2]) : 1.0;
      const double phh = hi_ok ? phi(hi[0], hi[1], hi[2]) : 1.0;
      const bool l_liq = phl < 0, h_liq = phh < 0;
      if (!l_liq && !h_liq) return;  // air face: left to extrapolation
      double ql, qh;
      if (l_liq && h_liq) {
        ql = q(lo[0], lo[1], lo[2]);
        qh = q(hi[0], hi[1], hi[2]);
      } else if (l_liq) {
        ql = q(lo[0], lo[1], lo[2]);
        const double th = theta(phh, dx, theta_min_);
        qh = ql * (th - 1) / th;
      } else {
        qh = q(hi[0], hi[1], hi[2]);
        const double th = theta(phl, dx, theta_min_);
        ql = qh * (th - 1) / th;
      }
      ua(i, j, k) -= (qh - ql) / dx;
    });
  }
  return st;
}

void PressureSolver::divergence(const MacField& u, const Field& phi, const FaceWeights& w, Field& div,
                                const MacField* u_solid) const {
  const Box3i own = dec_.owned(Stagger::Cell);
  const double dx = dec_.geometry().dx;
  div.fill(0);
  for_each(own, [&](int i, int j, int k) {
    if (phi(i, j, k) >= 0) return;
    double d = 0;
    for (int a = 0; a < 3; ++a) {
      Index3 hi{i, j, k};
      hi[a] += 1;
      auto flux = [&](int fi, int fj, int fk) {
        return face_flux(w(a, fi, fj, fk), u[a](fi, fj, fk), u_solid ? (*u_solid)[a](fi, fj, fk) : 0.0);
      };
      d += flux(hi[0], hi[1], hi[2]) - flux(i, j, k);
    }
    div(i, j, k) = d / dx;
  });
}

}  // namespace ghostflip
