#include "src/pressure/pressure.hpp"

#include <petscdmda.h>
#include <petscksp.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "decomposition/native.hpp"
#include "src/core/log.hpp"
#include "src/core/petsc.hpp"

namespace ghostflip::pressure {

using core::Box3i;
using core::Index3;
using core::Phase;
using grid::for_each;
using grid::Stagger;

/// "gfPressureBuild" from "pressure_" and "Build".
std::string event_name(const std::string& prefix, const char* what) {
  std::string n = prefix.substr(0, prefix.size() - (prefix.ends_with("_") ? 1 : 0));
  if (!n.empty()) n[0] = static_cast<char>(std::toupper(n[0]));
  return "gf" + n + what;
}

struct PressureSolver::Native {
  explicit Native(const std::string& prefix)
      : build(event_name(prefix, "Build").c_str()), solve(event_name(prefix, "Solve").c_str()) {}
  core::OwnedKSP ksp;
  core::OwnedDM mg_dm;       ///< width-1 cell DMDA giving PCMG its hierarchy (geometric multigrid only)
  core::Event build, solve;  ///< gfPressureBuild, gfPressureSolve (for the prefix pressure_)
};

/// One projection's linear system: the rows (owned liquid cells with an open
/// face, or every owned cell for geometric multigrid), A q = b and q.
struct PressureSolver::System {
  grid::BasicField<char> unknown;  ///< cells with an equation (owned and the ring the stencil reaches)
  Field index;                     ///< matrix row of each cell, -1: none; halos filled
  long long liquid = 0;            ///< owned cells with an equation
  long long local = 0, rows = 0;   ///< rows of this rank, of all ranks
  long long surface_faces = 0;     ///< this rank's liquid faces to air (none anywhere: singular)
  core::OwnedMat A;
  core::OwnedVec b, x;
  std::unique_ptr<Multigrid> mg;  ///< matrix free: A's stencil and the V-cycle
};

namespace {
/// The flux (per unit area) through a face with open fraction w: the
/// fluid's over the open part, the solid's (u_solid . n) over the rest.
inline double face_flux(double w, double u, double u_solid) {
  return w * u + (1 - w) * u_solid;
}

/// Face f (axis a) lies on a container wall.
inline bool on_wall(int a, const Index3& f, const grid::GridGeometry& g) {
  return f[a] == 0 || f[a] == g.cells[a];
}

/// The flux through face f of axis a (face_flux; a closed face has no fluid
/// velocity to read), or with walls_from_u the value u holds at a closed
/// container-wall face (PressureSolver::separate_walls).
inline double flux_at(const MacField& u, const FaceWeights& w, const MacField* u_solid, bool walls_from_u,
                      const grid::GridGeometry& g, int a, const Index3& f) {
  const double wf = w(a, f[0], f[1], f[2]);
  if (walls_from_u && wf <= 0 && on_wall(a, f, g)) return u[a](f[0], f[1], f[2]);
  return face_flux(wf, wf > 0 ? u[a](f[0], f[1], f[2]) : 0.0, u_solid ? (*u_solid)[a](f[0], f[1], f[2]) : 0.0);
}

/// Ghost-fluid fraction: where between a liquid centre and an air centre the
/// surface lies, from the air cell's interface distance d (section 4 of the
/// paper: the surface is d from the air centre, so theta = 1 - d/dx),
/// clamped away from 0 to keep the matrix well conditioned.
inline double theta(double d_air, double dx, double theta_min) {
  return std::clamp(1.0 - d_air / dx, theta_min, 1.0);
}

/// Calls f(axis, face, neighbour cell, outward sign) for the six faces of
/// cell (i,j,k): for axis a the low face is (i,j,k) and the high face
/// (i,j,k)+e_a in the face field of axis a.
template <class F>
void for_faces(int i, int j, int k, F&& f) {
  for (int a = 0; a < 3; ++a) {
    Index3 lo{i, j, k}, hi{i, j, k}, nb_lo{i, j, k}, nb_hi{i, j, k};
    hi[a] += 1;
    nb_lo[a] -= 1;
    nb_hi[a] += 1;
    f(a, lo, nb_lo, -1.0);
    f(a, hi, nb_hi, +1.0);
  }
}

/// The matrix-free operator and preconditioner as PETSc callbacks: out =
/// op(in) on the arrays (no C++ exception may cross PETSc's C frames).
PetscErrorCode call_multigrid(Multigrid* mg, void (Multigrid::*op)(const double*, double*), Vec in, Vec out) {
  const PetscScalar* ii;
  PetscScalar* oo;
  PetscCall(VecGetArrayRead(in, &ii));
  PetscCall(VecGetArray(out, &oo));
  PetscErrorCode err = 0;
  try {
    (mg->*op)(ii, oo);
  } catch (const std::exception&) {
    err = PETSC_ERR_LIB;
  }
  PetscCall(VecRestoreArrayRead(in, &ii));
  PetscCall(VecRestoreArray(out, &oo));
  return err;
}

PetscErrorCode shell_mult(Mat A, Vec x, Vec y) {
  Multigrid* mg = nullptr;
  PetscCall(MatShellGetContext(A, &mg));
  return call_multigrid(mg, &Multigrid::apply, x, y);
}

PetscErrorCode shell_vcycle(PC pc, Vec r, Vec z) {
  Multigrid* mg = nullptr;
  PetscCall(PCShellGetContext(pc, &mg));
  return call_multigrid(mg, &Multigrid::precondition, r, z);
}

/// One row of A for an unknown cell (i,j,k): calls neighbour(nb, c_f) for
/// each open face to another unknown (A_ij = -c_f) and returns A_ii = sum_f
/// c_f (+ c_f / theta to air), c_f = w_f (/ rho_f with a density); faces to
/// air are counted in *surface_faces where given, and the least theta of
/// them goes into *theta_least where given (left as it is without faces to
/// air). The one definition of the operator, for the assembled matrix and
/// the matrix-free stencil.
template <class F>
double stencil_row(const grid::BasicField<char>& unknown, const Field& phi, const FaceWeights& w,
                   const MacField* density, const grid::GridGeometry& g, double theta_min, int i, int j, int k,
                   long long* surface_faces, F&& neighbour, double* theta_least = nullptr) {
  double diag = 0;
  for_faces(i, j, k, [&](int a, const Index3& f, const Index3& nb, double) {
    double wf = w(a, f[0], f[1], f[2]);
    if (wf <= 0) return;
    for (int b = 0; b < 3; ++b)
      if (nb[b] < 0 || nb[b] >= g.cells[b]) return;  // the domain's wall
    if (density) wf /= (*density)[a](f[0], f[1], f[2]);
    if (unknown(nb[0], nb[1], nb[2])) {
      diag += wf;
      neighbour(nb, wf);
    } else {
      const double th = theta(phi(nb[0], nb[1], nb[2]), g.dx, theta_min);
      diag += wf / th;
      if (surface_faces) ++*surface_faces;
      if (theta_least) *theta_least = std::min(*theta_least, th);
    }
  });
  return diag;
}

void create_ksp(core::OwnedKSP& ksp, MPI_Comm comm, DM mg_dm, const std::string& prefix, double rtol,
                bool matrix_free) {
  GF_PETSC(KSPCreate(comm, ksp.out()));
  GF_PETSC(KSPSetOptionsPrefix(ksp, prefix.c_str()));
  GF_PETSC(KSPSetType(ksp, KSPCG));
  PC pc;
  GF_PETSC(KSPGetPC(ksp, &pc));
  // Default preconditioner: see docs/performance.md (pressure preconditioners).
  // The matrix-free V-cycle is a shell that solve_system wires to the step's levels.
  GF_PETSC(PCSetType(pc, matrix_free ? PCSHELL : PCBJACOBI));
  if (matrix_free) GF_PETSC(PCShellSetName(pc, "mfmg: matrix-free geometric multigrid V-cycle"));
  GF_PETSC(KSPSetTolerances(ksp, rtol, 1e-30, PETSC_DEFAULT, 1000));
  GF_PETSC(KSPSetInitialGuessNonzero(ksp, PETSC_TRUE));
  GF_PETSC(KSPSetNormType(ksp, KSP_NORM_UNPRECONDITIONED));
  if (mg_dm) {
    GF_PETSC(KSPSetDM(ksp, mg_dm));
    GF_PETSC(KSPSetDMActive(ksp, PETSC_FALSE));  // the operator is ours; the DM gives the hierarchy
  }
  if (matrix_free) {
    // mfmg is ours, not a PETSc type: PCSetFromOptions sees "shell" (the PC
    // set above), and the database is left as it was for the next solver
    // (the user's value, or none for the default).
    const std::string key = "-" + prefix + "pc_type";
    PetscBool given = PETSC_FALSE;
    GF_PETSC(PetscOptionsHasName(nullptr, nullptr, key.c_str(), &given));  // (marks it used)
    GF_PETSC(PetscOptionsSetValue(nullptr, key.c_str(), PCSHELL));
    const PetscErrorCode err = KSPSetFromOptions(ksp);
    if (given)
      GF_PETSC(PetscOptionsSetValue(nullptr, key.c_str(), "mfmg"));
    else
      GF_PETSC(PetscOptionsClearValue(nullptr, key.c_str()));
    GF_PETSC(PetscOptionsHasName(nullptr, nullptr, key.c_str(), &given));
    GF_PETSC(err);
  } else {
    GF_PETSC(KSPSetFromOptions(ksp));
  }
  // preonly applies the preconditioner to b once: no initial guess to use
  // (PETSc refuses a nonzero one).
  PetscBool preonly = PETSC_FALSE;
  GF_PETSC(PetscObjectTypeCompare(reinterpret_cast<PetscObject>(ksp.get()), KSPPREONLY, &preonly));
  if (preonly) GF_PETSC(KSPSetInitialGuessNonzero(ksp, PETSC_FALSE));
}
}  // namespace

PressureSolver::PressureSolver(const Decomposition& dec, const std::string& prefix, double rtol)
    : dec_(dec), prefix_(prefix), rtol_(rtol), native_(std::make_unique<Native>(prefix)) {
  const char* pre = prefix_.c_str();
  // -pressure_theta_min: smallest ghost-fluid fraction (see theta() above).
  PetscBool set = PETSC_FALSE;
  PetscReal theta_min = theta_min_;
  GF_PETSC(PetscOptionsGetReal(nullptr, pre, "-theta_min", &theta_min, &set));
  if (set && !(theta_min > 0 && theta_min <= 1))
    throw core::InputError("option -" + prefix_ + "theta_min: expected a number in (0, 1], got " +
                           std::to_string(theta_min));
  theta_min_ = theta_min;
  mg_options_.theta_min = theta_min_;  // the coarse levels' faces to air clamp alike
  // Block Jacobi (the default before the matrix-free multigrid) takes ICC(0)
  // in each block unless -pressure_sub_pc_type says otherwise: set through
  // the options database so that -pressure_sub_pc_type and friends still
  // override it.
  char type[64] = "";
  GF_PETSC(PetscOptionsGetString(nullptr, pre, "-pc_type", type, sizeof type, &set));
  const bool pc_given = set;
  const std::string pc_type = type;
  // Default: the matrix-free multigrid V-cycle, the fastest per solve in
  // scripts/bench from 32^3 up and the one whose iterations stay flat
  // (docs/performance.md, pressure preconditioners).
  if (!pc_given || pc_type == "mfmg") {
    matrix_free_ = true;
    PetscInt v = mg_options_.sweeps;
    GF_PETSC(PetscOptionsGetInt(nullptr, pre, "-mfmg_sweeps", &v, &set));
    if (set && v < 1)
      throw core::InputError("option -" + prefix_ + "mfmg_sweeps: expected at least 1, got " + std::to_string(v));
    mg_options_.sweeps = static_cast<int>(v);
    v = mg_options_.max_levels;
    GF_PETSC(PetscOptionsGetInt(nullptr, pre, "-mfmg_levels", &v, &set));
    if (set && v < 1)
      throw core::InputError("option -" + prefix_ + "mfmg_levels: expected at least 1, got " + std::to_string(v));
    mg_options_.max_levels = static_cast<int>(v);
    v = mg_options_.coarse_sweeps;
    GF_PETSC(PetscOptionsGetInt(nullptr, pre, "-mfmg_coarse_sweeps", &v, &set));
    if (set && v < 0)
      throw core::InputError("option -" + prefix_ +
                             "mfmg_coarse_sweeps: expected at least 0 (0: twice the coarsest "
                             "level's largest extent, at most 16), got " +
                             std::to_string(v));
    mg_options_.coarse_sweeps = static_cast<int>(v);
    v = mg_options_.gather_cells;
    GF_PETSC(PetscOptionsGetInt(nullptr, pre, "-mfmg_gather_cells", &v, &set));
    if (set && v < 0)
      throw core::InputError("option -" + prefix_ + "mfmg_gather_cells: expected at least 0, got " + std::to_string(v));
    mg_options_.gather_cells = static_cast<int>(v);
  }
  const bool bjacobi = pc_given && pc_type == PCBJACOBI;
  GF_PETSC(PetscOptionsHasName(nullptr, pre, "-sub_pc_type", &set));
  // Only for block Jacobi, so that it is never an option left unused.
  if (!set && bjacobi) {
    GF_PETSC(PetscOptionsSetValue(nullptr, ("-" + prefix_ + "sub_pc_type").c_str(), "icc"));
    // Read once (marks it used): a solver that never solves, such as the
    // volume correction's in a run that needs none, must not have its
    // default reported as an unused option.
    GF_PETSC(PetscOptionsHasName(nullptr, pre, "-sub_pc_type", &set));
  }
  GF_PETSC(PetscOptionsGetString(nullptr, pre, "-pc_type", type, sizeof type, &set));
  if (set && std::string(type) == PCMG) setup_geometric_mg();
  // The options are checked here, before step 1, as bad input (exit 2): an
  // unknown -pressure_pc_type gave a PETSc trace and exit 1, and a KSP that
  // cannot solve this system died after frame 0.
  GF_PETSC(PetscPushErrorHandler(PetscReturnErrorHandler, nullptr));
  std::string failed;
  try {
    create_ksp(native_->ksp, decomposition::comm(dec_), native_->mg_dm, prefix_, rtol_, matrix_free_);
  } catch (const std::exception& e) {
    failed = e.what();
  }
  GF_PETSC(PetscPopErrorHandler());
  if (!failed.empty()) {
    std::string given;
    for (const char* o : {"-ksp_type", "-pc_type", "-sub_pc_type", "-sub_ksp_type"}) {
      char v[64] = "";
      PetscBool has = PETSC_FALSE;
      GF_PETSC(PetscOptionsGetString(nullptr, pre, o, v, sizeof v, &has));
      if (has) given += std::string(given.empty() ? "" : ", ") + "-" + prefix_ + (o + 1) + " " + v;
    }
    throw core::InputError("PETSc rejected the solver options (" + (given.empty() ? std::string("none given") : given) +
                           "): an unknown type or a value it cannot use; `ghostflip SCENE -help` lists the types "
                           "this PETSc has");
  }
  KSPType kt;
  PCType pt;
  PC pc;
  GF_PETSC(KSPGetType(native_->ksp, &kt));
  GF_PETSC(KSPGetPC(native_->ksp, &pc));
  GF_PETSC(PCGetType(pc, &pt));
  PetscReal r, a, d;
  PetscInt it;
  GF_PETSC(KSPGetTolerances(native_->ksp, &r, &a, &d, &it));
  if (!(r > 0 && r < 1))
    throw core::InputError("option -" + prefix_ + "ksp_rtol: expected a number in (0, 1), got " + std::to_string(r));
  if (!(a >= 0)) throw core::InputError("option -" + prefix_ + "ksp_atol: expected a number >= 0");
  if (it < 1) throw core::InputError("option -" + prefix_ + "ksp_max_it: expected at least 1");
  const std::string ks = kt, ps = pt;
  if (ks == KSPPREONLY && ps != PCLU && ps != PCCHOLESKY)
    throw core::InputError("options -" + prefix_ + "ksp_type preonly -" + prefix_ + "pc_type " + ps +
                           ": preonly applies the preconditioner once, which solves the system only with a direct "
                           "factorisation (-" +
                           prefix_ + "pc_type lu or cholesky)");
}

PressureSolver::~PressureSolver() = default;

void PressureSolver::setup_geometric_mg() {
  // Geometric multigrid on the DMDA hierarchy (PCMG with Galerkin coarse
  // operators, in the spirit of McAdams et al. 2010): PCMG needs the
  // operator in the DMDA's layout, so in this mode every owned cell is a row
  // (cells off the liquid get identity rows) and a width-1 cell DMDA with the
  // solver's ownership ranges provides DMCoarsen and the interpolation.
  // Cell-centred grids coarsen by 2 with piecewise-constant (Q0) transfer.
  full_box_ = true;
  const Index3& P = dec_.process_grid();
  const PetscInt m = P[0], nn = P[1], p = P[2];
  std::array<std::vector<PetscInt>, 3> widths;
  const PetscInt* r[3];
  const std::array<std::vector<int>, 3> split = dec_.ranges();
  for (int a = 0; a < 3; ++a) {
    widths[a].assign(split[a].begin(), split[a].end());
    r[a] = widths[a].data();
  }
  const Index3& n = dec_.geometry().cells;
  GF_PETSC(DMDACreate3d(decomposition::comm(dec_), DM_BOUNDARY_NONE, DM_BOUNDARY_NONE, DM_BOUNDARY_NONE,
                        DMDA_STENCIL_STAR, n[0], n[1], n[2], m, nn, p, 1, 1, r[0], r[1], r[2], native_->mg_dm.out()));
  GF_PETSC(DMSetUp(native_->mg_dm));
  GF_PETSC(DMDASetInterpolationType(native_->mg_dm, DMDA_Q0));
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
  const char* pre = prefix_.c_str();
  GF_PETSC(PetscOptionsHasName(nullptr, pre, "-pc_mg_levels", &set));
  if (!set)
    GF_PETSC(PetscOptionsSetValue(nullptr, ("-" + prefix_ + "pc_mg_levels").c_str(), std::to_string(levels).c_str()));
  GF_PETSC(PetscOptionsHasName(nullptr, pre, "-pc_mg_galerkin", &set));
  if (!set) GF_PETSC(PetscOptionsSetValue(nullptr, ("-" + prefix_ + "pc_mg_galerkin").c_str(), "both"));
}

grid::BasicField<char> PressureSolver::mark_unknowns(const Field& phi, const FaceWeights& w) const {
  // The liquid cells that have an open face (a cell sealed in a solid has no
  // equation), tested once per cell over the owned cells and the ring of
  // ghost cells the stencil reaches.
  const Index3& n = dec_.geometry().cells;
  grid::BasicField<char> unknown = dec_.make_field<char>(Stagger::Cell, 0);
  Box3i ring = dec_.owned(Stagger::Cell);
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
  return unknown;
}

void PressureSolver::assemble(System& sys, const Field& phi, const FaceWeights& w, const Field& q, const Rhs& rhs,
                              const MacField* density) const {
  // A q = b with A_ii = sum_f c_f (+ c_f/theta to air), A_ij = -c_f, c_f =
  // w_f (rho0 / rho_f with a density); b from rhs.
  const Box3i own = dec_.owned(Stagger::Cell);
  const Index3& n = dec_.geometry().cells;
  auto is_unknown = [&](const Index3& c) { return sys.unknown(c[0], c[1], c[2]) != 0; };
  auto in_domain = [&](const Index3& c) {
    return c[0] >= 0 && c[0] < n[0] && c[1] >= 0 && c[1] < n[1] && c[2] >= 0 && c[2] < n[2];
  };
  // Preallocation: the neighbours of each row on this rank and off it.
  std::vector<PetscInt> d_nnz(sys.local, 1), o_nnz(sys.local, 0);
  long long r = 0;
  for_each(own, [&](int i, int j, int k) {
    if (sys.index(i, j, k) < 0) return;
    if (is_unknown({i, j, k}))
      for_faces(i, j, k, [&](int a, const Index3& f, const Index3& nb, double) {
        if (w(a, f[0], f[1], f[2]) <= 0 || !in_domain(nb)) return;
        if (!is_unknown(nb))
          ++sys.surface_faces;
        else if (own.contains(nb[0], nb[1], nb[2]))
          ++d_nnz[r];
        else
          ++o_nnz[r];
      });
    ++r;  // identity rows (geometric multigrid layout) have the diagonal only
  });
  const MPI_Comm comm = decomposition::comm(dec_);
  GF_PETSC(MatCreateAIJ(comm, sys.local, sys.local, sys.rows, sys.rows, 0, d_nnz.data(), 0, o_nnz.data(), sys.A.out()));
  GF_PETSC(MatSetOption(sys.A, MAT_SPD, PETSC_TRUE));
  GF_PETSC(MatCreateVecs(sys.A, sys.x.out(), sys.b.out()));
  PetscScalar *bb, *xx;
  GF_PETSC(VecGetArray(sys.b, &bb));
  GF_PETSC(VecGetArray(sys.x, &xx));
  r = 0;
  for_each(own, [&](int i, int j, int k) {
    if (sys.index(i, j, k) < 0) return;
    const PetscInt row = static_cast<PetscInt>(sys.index(i, j, k));
    PetscInt cols[7] = {row};
    PetscScalar vals[7];
    int nc = 1;
    double diag = 0;
    if (is_unknown({i, j, k})) {
      diag = stencil_row(sys.unknown, phi, w, density, dec_.geometry(), theta_min_, i, j, k, nullptr,
                         [&](const Index3& nb, double c) {
                           cols[nc] = static_cast<PetscInt>(sys.index(nb[0], nb[1], nb[2]));
                           vals[nc++] = -c;
                         });
      bb[r] = rhs(i, j, k);
      xx[r] = q(i, j, k);  // warm start from the last solve
    } else {               // identity row (geometric multigrid layout)
      diag = 1;
      bb[r] = 0;
      xx[r] = 0;
    }
    vals[0] = diag;
    GF_PETSC(MatSetValues(sys.A, 1, &row, nc, cols, vals, INSERT_VALUES));
    ++r;
  });
  GF_PETSC(VecRestoreArray(sys.b, &bb));
  GF_PETSC(VecRestoreArray(sys.x, &xx));
  GF_PETSC(MatAssemblyBegin(sys.A, MAT_FINAL_ASSEMBLY));
  GF_PETSC(MatAssemblyEnd(sys.A, MAT_FINAL_ASSEMBLY));
}

void PressureSolver::build_matrix_free(System& sys, const Field& phi, const FaceWeights& w, const Field& q,
                                       const Rhs& rhs, const MacField* density, const std::function<void()>& built) {
  // The same A as assemble() (the fine operator's stencil), held as
  // coefficient fields on the grid: A_ii in diag, -A_ij in the coupling of
  // the face between the two cells.
  const Box3i own = dec_.owned(Stagger::Cell);
  const Box3i gh = dec_.ghosted(Stagger::Cell);
  auto coef = [&w, density](int a, int i, int j, int k) {
    const double wf = w(a, i, j, k);
    return density && wf > 0 ? wf / (*density)[a](i, j, k) : wf;
  };
  FineOperator f;
  f.diag = dec_.make_field(Stagger::Cell, 0.0);
  // Without a density the couplings are the face weights, floats: stored
  // as such (exactly), 12 bytes per cell fewer.
  if (density)
    for (Field& c : f.coupling) c = dec_.make_field(Stagger::Cell, 0.0);
  else
    for (auto& c : f.coupling_f) c = dec_.make_field<float>(Stagger::Cell, 0.0f);
  f.role = dec_.make_field<char>(Stagger::Cell, 0);
  // The liquid fraction along the surface's normal (FineOperator::fraction):
  // an unknown's from its faces' ghost-fluid theta, air's from its distance.
  f.fraction = dec_.make_field<unsigned char>(Stagger::Cell, 0);
  auto fraction = [](double v) { return static_cast<unsigned char>(std::clamp(v, 0.0, 1.0) * kFractionScale + 0.5); };
  for_each(gh, [&](int i, int j, int k) {
    if (!sys.unknown(i, j, k)) return;
    for (int a = 0; a < 3; ++a) {
      Index3 lo{i, j, k};
      lo[a] -= 1;
      if (lo[a] < gh.lo[a] || !sys.unknown(lo[0], lo[1], lo[2])) continue;
      const double c = coef(a, i, j, k);
      if (!(c > 0)) continue;
      if (density)
        f.coupling[a](i, j, k) = c;
      else
        f.coupling_f[a](i, j, k) = w(a, i, j, k);
    }
  });
  const MPI_Comm comm = decomposition::comm(dec_);
  GF_PETSC(VecCreateMPI(comm, sys.local, sys.rows, sys.b.out()));
  GF_PETSC(VecDuplicate(sys.b, sys.x.out()));
  PetscScalar *bb, *xx;
  GF_PETSC(VecGetArray(sys.b, &bb));
  GF_PETSC(VecGetArray(sys.x, &xx));
  long long r = 0;
  // Without solids every face but the walls' is open, so every cell has
  // one where some axis has two cells or more.
  const core::Index3& cells = dec_.geometry().cells;
  const bool all_open = !w.stored(0) && (cells[0] > 1 || cells[1] > 1 || cells[2] > 1);
  for_each(own, [&](int i, int j, int k) {
    if (!sys.unknown(i, j, k)) {
      bool open = all_open;
      if (!open)
        for_faces(i, j, k, [&](int a, const Index3& fc, const Index3&, double) {
          open = open || w(a, fc[0], fc[1], fc[2]) > 0;
        });
      f.role(i, j, k) = static_cast<char>(phi(i, j, k) >= 0 && open ? CellRole::Air : CellRole::None);
      const double d = phi(i, j, k), dx = dec_.geometry().dx;
      if (d < 0.5 * dx) f.fraction(i, j, k) = fraction(0.5 - d / dx);  // else 0, as made
      return;
    }
    f.role(i, j, k) = static_cast<char>(CellRole::Unknown);
    double theta_least = 1;
    f.diag(i, j, k) = stencil_row(
        sys.unknown, phi, w, density, dec_.geometry(), theta_min_, i, j, k, &sys.surface_faces,
        [](const Index3&, double) {}, &theta_least);
    f.fraction(i, j, k) = fraction(0.5 + theta_least);
    bb[r] = rhs(i, j, k);
    xx[r++] = q(i, j, k);  // warm start from the last solve
  });
  GF_PETSC(VecRestoreArray(sys.b, &bb));
  GF_PETSC(VecRestoreArray(sys.x, &xx));
  if (built) built();  // before the levels: the build's peak of memory is theirs
  f.open = [&coef](int a, int j, int k, int i0, int i1, double* out) {
    for (int i = i0; i < i1; ++i) out[i - i0] = coef(a, i, j, k);
  };
  sys.mg = std::make_unique<Multigrid>(dec_, std::move(f), mg_grids_, mg_options_);
  if (sys.mg->rows() != sys.local) throw std::logic_error("multigrid rows differ from the pressure rows");
  GF_PETSC(MatCreateShell(comm, sys.local, sys.local, sys.rows, sys.rows, sys.mg.get(), sys.A.out()));
  GF_PETSC(MatShellSetOperation(sys.A, MATOP_MULT, reinterpret_cast<void (*)(void)>(shell_mult)));
}

void PressureSolver::solve_system(System& sys, ProjectionStats& st) {
  const MPI_Comm comm = decomposition::comm(dec_);
  if (st.singular) {
    // No free surface: the pressure is fixed up to a constant over the
    // liquid: the constant vector, or in the multigrid layout the indicator
    // of the liquid rows, is the null space.
    core::OwnedNullSpace ns;
    if (full_box_) {
      core::OwnedVec z;
      GF_PETSC(VecDuplicate(sys.x, z.out()));
      PetscScalar* zz;
      GF_PETSC(VecGetArray(z, &zz));
      long long r = 0;
      for_each(dec_.owned(Stagger::Cell), [&](int i, int j, int k) { zz[r++] = sys.unknown(i, j, k) ? 1.0 : 0.0; });
      GF_PETSC(VecRestoreArray(z, &zz));
      GF_PETSC(VecNormalize(z, nullptr));
      Vec zv = z;
      GF_PETSC(MatNullSpaceCreate(comm, PETSC_FALSE, 1, &zv, ns.out()));
    } else {
      GF_PETSC(MatNullSpaceCreate(comm, PETSC_TRUE, 0, nullptr, ns.out()));
    }
    GF_PETSC(MatSetNullSpace(sys.A, ns));
    GF_PETSC(MatNullSpaceRemove(ns, sys.b));
  }
  // The liquid cells change from step to step, and neither a KSP nor the
  // multigrid levels inside its PC can change sizes (KSPReset does not clear
  // GAMG's levels in PETSc 3.18): a new KSP per solve, configured from the
  // options again; it is destroyed right after, with its preconditioner (for
  // ICC a factored copy of A), so that it is not part of the step's memory peak.
  Phase ph(native_->solve);
  if (!native_->ksp) create_ksp(native_->ksp, comm, native_->mg_dm, prefix_, rtol_, matrix_free_);
  GF_PETSC(KSPSetOperators(native_->ksp, sys.A, sys.A));
  if (matrix_free_) {
    PC pc;
    GF_PETSC(KSPGetPC(native_->ksp, &pc));
    GF_PETSC(PCShellSetContext(pc, sys.mg.get()));
    GF_PETSC(PCShellSetApply(pc, shell_vcycle));
  }
  GF_PETSC(KSPSolve(native_->ksp, sys.b, sys.x));
  KSPConvergedReason reason;
  PetscInt its;
  GF_PETSC(KSPGetConvergedReason(native_->ksp, &reason));
  GF_PETSC(KSPGetIterationNumber(native_->ksp, &its));
  GF_PETSC(KSPGetResidualNorm(native_->ksp, &st.residual));
  st.iterations = static_cast<int>(its);
  native_->ksp.reset();
  if (reason < 0)
    throw core::SolverDiverged(std::string("pressure solve did not converge: ") + KSPConvergedReasons[reason] +
                                   " after " + std::to_string(its) + " iterations",
                               st.iterations, static_cast<int>(reason));
}

void PressureSolver::apply_gradient(MacField& u, const Field& phi, const FaceWeights& w, const Field& q,
                                    const MacField* u_solid, const MacField* density, bool walls_from_u) const {
  // u -= grad q on every open face next to a liquid cell; a face between
  // liquid and air uses the ghost-fluid pressure q_air = q_liq (theta-1)/theta.
  const double dx = dec_.geometry().dx;
  const grid::GridGeometry& geo = dec_.geometry();
  const Box3i& cb = phi.ghosted();
  auto same = [](const Box3i& x, const Box3i& y) { return x.lo == y.lo && x.hi == y.hi; };
  for (int a = 0; a < 3; ++a) {
    Field& ua = u[a];
    const Box3i& fb = ua.ghosted();
    const grid::BasicField<float>* wa = w.stored(a);
    const Field* us = u_solid ? &(*u_solid)[a] : nullptr;
    const Field* rho = density ? &(*density)[a] : nullptr;
    // The fields are the decomposition's (make_field, make_mac): a face
    // field shares its box with the weights, the solid's velocity and the
    // density, a cell field with the other cell fields.
    if (!same(q.ghosted(), cb) || (wa && !same(wa->ghosted(), fb)) || (us && !same(us->ghosted(), fb)) ||
        (rho && !same(rho->ghosted(), fb)))
      throw std::logic_error("apply_gradient: fields over different boxes");
    // Row by row along x with running indices, without an index product
    // per field read (this visits every face of the ghosted box once per
    // projection and once per volume correction).
    const long long sa = phi.stride(a);  // from a face's high cell to its low one
    for (int k = fb.lo[2]; k < fb.hi[2]; ++k)
      for (int j = fb.lo[1]; j < fb.hi[1]; ++j) {
        const Index3 row{fb.lo[0], j, k};
        const long long f0 = ua.at(row[0], j, k);
        double* ur = ua.data() + f0;
        const float* wr = wa ? wa->data() + f0 : nullptr;
        const double* usr = us ? us->data() + f0 : nullptr;
        const double* rr = rho ? rho->data() + f0 : nullptr;
        // The cell rows of the faces' high and low cells: in the held box
        // or not, along y and z for the whole row.
        const bool hi_row = j >= cb.lo[1] && j < cb.hi[1] && k >= cb.lo[2] && k < cb.hi[2];
        const int jl = j - (a == 1), kl = k - (a == 2);
        const bool lo_row = jl >= cb.lo[1] && jl < cb.hi[1] && kl >= cb.lo[2] && kl < cb.hi[2];
        const long long c0 = (row[0] - cb.lo[0]) + phi.stride(1) * (j - cb.lo[1]) + phi.stride(2) * (k - cb.lo[2]);
        const double* ph = phi.data();  // cell (i, j, k) at c0 + n, its low neighbour along a at c0 + n - sa
        const double* qc = q.data();
        const int idx_row = a == 1 ? j : k;  // the face's index along a off the x rows
        for (int i = fb.lo[0], n = 0; i < fb.hi[0]; ++i, ++n) {
          const int idx = a == 0 ? i : idx_row;
          const float wf = wr ? wr[n] : (idx == 0 || idx == geo.cells[a] ? 0.0f : 1.0f);
          if (wf <= 0) {
            if (walls_from_u && (idx == 0 || idx == geo.cells[a])) continue;  // its value is its flux
            ur[n] = usr ? usr[n] : 0.0;                                       // closed face: the solid's velocity
            continue;
          }
          const bool hi_ok = hi_row && i >= cb.lo[0] && i < cb.hi[0];
          const int il = i - (a == 0);
          const bool lo_ok = lo_row && il >= cb.lo[0] && il < cb.hi[0];
          const long long c = c0 + n;
          const double phl = lo_ok ? ph[c - sa] : 1.0;
          const double phh = hi_ok ? ph[c] : 1.0;
          const bool l_liq = phl < 0, h_liq = phh < 0;
          if (!l_liq && !h_liq) continue;  // air face: left to extrapolation
          double ql, qhv;
          if (l_liq && h_liq) {
            ql = qc[c - sa];
            qhv = qc[c];
          } else if (l_liq) {
            ql = qc[c - sa];
            const double th = theta(phh, dx, theta_min_);
            qhv = ql * (th - 1) / th;
          } else {
            qhv = qc[c];
            const double th = theta(phl, dx, theta_min_);
            ql = qhv * (th - 1) / th;
          }
          ur[n] -= (qhv - ql) / (dx * (rr ? rr[n] : 1.0));
        }
      }
  }
}

long long PressureSolver::separate_walls(MacField& u, const Field& phi, const FaceWeights& w, const Field& q,
                                         const SeparatingWalls& separating) const {
  // Decided from fields whose halos are filled (phi, q: the previous
  // solve's; u after forces), so a ghost face agrees with its owner's.
  const grid::GridGeometry& g = dec_.geometry();
  const Box3i own = dec_.owned(Stagger::Cell);
  const Box3i& held = phi.ghosted();
  // A liquid cell with an open face to air, and clear of the solids (each
  // face fully open or a container wall's). Only where air is beside it can
  // air reach the wall: the flux a separated face lets in leaves through
  // that free surface, where deeper in the liquid (a pool against the
  // ceiling) it would have to be pressed out through the liquid. A cell
  // that a solid cuts, or liquid inside a solid for the pressure alone
  // (LiquidStage::extend_into_solids), has no velocity of its own at its
  // wall face: a fast paddle standing on the floor blew up from such faces.
  auto surface_cell = [&](const Index3& c) {
    if (!held.contains(c[0], c[1], c[2]) || phi(c[0], c[1], c[2]) >= 0) return false;
    // A cell at the ghosted box's edge, whose faces or neighbours lie
    // beyond it, stays held: the halo fill after the projection gives its
    // faces their owners' values.
    bool air = false, clear = true, inside = true;
    for_faces(c[0], c[1], c[2], [&](int b, const Index3& f, const Index3& nb, double) {
      const bool wall = nb[b] < 0 || nb[b] >= g.cells[b];
      if (!u[b].ghosted().contains(f[0], f[1], f[2]) || (!wall && !held.contains(nb[0], nb[1], nb[2]))) {
        inside = false;
        return;
      }
      const float wf = w(b, f[0], f[1], f[2]);
      clear = clear && (wall || wf >= 1);
      air = air || (!wall && wf > 0 && phi(nb[0], nb[1], nb[2]) >= 0);
    });
    return inside && air && clear;
  };
  long long separated = 0;
  for (int a = 0; a < 3; ++a) {
    Field& ua = u[a];
    for (const int wall : {0, g.cells[a]}) {
      Box3i plane = ua.ghosted();
      if (wall < plane.lo[a] || wall >= plane.hi[a]) continue;
      plane.lo[a] = wall;
      plane.hi[a] = wall + 1;
      // The liquid leaves the low wall with u > 0, the high one with u < 0.
      const double out = wall == 0 ? 1.0 : -1.0;
      for_each(plane, [&](int i, int j, int k) {
        if (w(a, i, j, k) > 0) return;  // open: not a wall face
        Index3 c{i, j, k};
        if (wall != 0) c[a] -= 1;  // the cell inside the wall
        double& uf = ua(i, j, k);
        if (out * uf > 0 && surface_cell(c) && q(c[0], c[1], c[2]) <= separating.q_hold) {
          separated += own.contains(c[0], c[1], c[2]);
          return;  // the liquid's velocity: it leaves the wall
        }
        uf = 0;  // the wall at rest holds u . n = 0
      });
    }
  }
  return separated;
}

ProjectionStats PressureSolver::project(MacField& u, const Field& phi, const FaceWeights& w, Field& q,
                                        const MacField* u_solid, const MacField* density,
                                        const SeparatingWalls* separating) {
  // b_i = -dx * sum_f (w_f u_f + (1 - w_f) u_solid,f) . n_out (static solids: u_solid = 0), a
  // container wall's closed face with the flux separate_walls left in u.
  const double dx = dec_.geometry().dx;
  const long long separated = separating ? separate_walls(u, phi, w, q, *separating) : 0;
  const bool walls_from_u = separating != nullptr;
  ProjectionStats st = solve_cells(
      phi, w, q,
      [&](int i, int j, int k) {
        double div = 0;
        for_faces(i, j, k, [&](int a, const Index3& f, const Index3&, double sign) {
          div += sign * flux_at(u, w, u_solid, walls_from_u, dec_.geometry(), a, f);
        });
        return -dx * div;
      },
      density);
  if (st.unknowns > 0) apply_gradient(u, phi, w, q, u_solid, density, walls_from_u);
  if (separating) st.separated = dec_.sum(separated);
  return st;
}

ProjectionStats PressureSolver::solve(Field rhs, const Field& phi, const FaceWeights& w, Field& psi) {
  const double dx2 = dec_.geometry().dx * dec_.geometry().dx;
  return solve_cells(
      phi, w, psi, [&](int i, int j, int k) { return dx2 * rhs(i, j, k); }, nullptr, [&] { rhs = Field(); });
}

void PressureSolver::gradient(const Field& psi, const Field& phi, const FaceWeights& w, MacField& out) const {
  for (int a = 0; a < 3; ++a) out[a].fill(0);
  apply_gradient(out, phi, w, psi, nullptr);
}

ProjectionStats PressureSolver::solve_cells(const Field& phi, const FaceWeights& w, Field& q, const Rhs& rhs,
                                            const MacField* density, const std::function<void()>& built) {
  const Box3i own = dec_.owned(Stagger::Cell);
  ProjectionStats st;
  System sys;
  {
    Phase ph(native_->build);
    sys.unknown = mark_unknowns(phi, w);
    for_each(own, [&](int i, int j, int k) { sys.liquid += sys.unknown(i, j, k) != 0; });
    st.unknowns = dec_.sum(sys.liquid);
    if (st.unknowns == 0) {  // no liquid cell: nothing to project
      q.fill(0);
      return st;
    }
    // Rows: the liquid cells numbered contiguously per rank (offset by an
    // exclusive scan), or every owned cell in DMDA order for geometric
    // multigrid; the neighbours learn the numbers through the halo.
    sys.local = full_box_ ? own.volume() : sys.liquid;
    sys.rows = dec_.sum(sys.local);
    if (matrix_free_) {
      build_matrix_free(sys, phi, w, q, rhs, density, built);  // rows: the owned unknowns in order, no index field
    } else {
      sys.index = dec_.make_field(Stagger::Cell, -1.0);
      long long next = dec_.exscan(sys.local);
      for_each(own, [&](int i, int j, int k) {
        if (full_box_ || sys.unknown(i, j, k)) sys.index(i, j, k) = static_cast<double>(next++);
      });
      dec_.fill_halo(sys.index);
      assemble(sys, phi, w, q, rhs, density);
      if (built) built();
    }
    st.singular = dec_.sum(sys.surface_faces) == 0;
  }
  solve_system(sys, st);
  // q into the cell field (air cells 0), then the pressure gradient.
  q.fill(0);
  const PetscScalar* xx;
  GF_PETSC(VecGetArrayRead(sys.x, &xx));
  long long r = 0;
  for_each(own, [&](int i, int j, int k) {
    if (matrix_free_ ? !sys.unknown(i, j, k) : sys.index(i, j, k) < 0) return;
    const double v = xx[r++];
    if (sys.unknown(i, j, k)) q(i, j, k) = v;
  });
  GF_PETSC(VecRestoreArrayRead(sys.x, &xx));
  dec_.fill_halo(q);
  return st;
}

void PressureSolver::divergence(const MacField& u, const Field& phi, const FaceWeights& w, Field& div,
                                const MacField* u_solid, bool walls_from_u) const {
  const Box3i own = dec_.owned(Stagger::Cell);
  const double dx = dec_.geometry().dx;
  div.fill(0);
  for_each(own, [&](int i, int j, int k) {
    if (phi(i, j, k) >= 0) return;
    double d = 0;
    for (int a = 0; a < 3; ++a) {
      Index3 hi{i, j, k};
      hi[a] += 1;
      const grid::GridGeometry& g = dec_.geometry();
      d += flux_at(u, w, u_solid, walls_from_u, g, a, hi) - flux_at(u, w, u_solid, walls_from_u, g, a, {i, j, k});
    }
    div(i, j, k) = d / dx;
  });
}

}  // namespace ghostflip::pressure
