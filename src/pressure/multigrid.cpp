#include "src/pressure/multigrid.hpp"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <utility>

namespace ghostflip::pressure {

using core::Box3i;
using core::Index3;
using grid::for_each;
using grid::Stagger;

namespace {
/// The largest coarsest grid gathered onto every rank (32^3 cells).
constexpr double kMaxReplicaCells = 32768;
/// Runs between two HaloExchange::progress() calls in the kernels that
/// overlap an exchange: at 96^3 on 2 ranks a fine level's half-sweep does
/// about 2,000 runs, so some 30 calls of a few microseconds each.
constexpr int kProgressRuns = 64;

/// f(run) for the runs on (border) or off the border, letting `halo` move
/// every kProgressRuns runs.
template <class R, class F>
void for_runs(const std::vector<R>& runs, bool border, decomposition::HaloExchange& halo, F&& f) {
  int since = 0;
  for (const R& run : runs) {
    if (run.border != border) continue;
    if (++since == kProgressRuns) {
      since = 0;
      halo.progress();
    }
    f(run);
  }
}
}  // namespace

Multigrid::Multigrid(const Decomposition& dec, FineOperator fine, CoarseGrids& coarse, const MultigridOptions& options)
    : opt_(options),
      fine_open_(std::move(fine.open)),
      fine_fraction_(std::move(fine.fraction)),
      fine_role_(std::move(fine.role)) {
  if (fine_fraction_.size() != fine_role_.size())
    throw std::logic_error("multigrid: the fine level needs its liquid fractions (FineOperator::fraction)");
  levels_.reserve(static_cast<size_t>(opt_.max_levels));
  Level& l0 = levels_.emplace_back();
  l0.dec = &dec;
  l0.d = std::move(fine.diag);
  l0.c = std::move(fine.coupling);
  l0.cf = std::move(fine.coupling_f);
  l0.float_c = l0.cf[0].size() > 0;
  l0.x = dec.make_field(Stagger::Cell, 0.0);
  l0.b = dec.make_field(Stagger::Cell, 0.0);
  list_cells(l0, 0);
  rows_ = l0.cells;
  for (;;) {
    const Level& f = levels_.back();
    const Index3& n = f.dec->geometry().cells;
    bool ok = levels() < opt_.max_levels;
    for (int a = 0; a < 3; ++a) ok = ok && n[a] / 2 >= opt_.min_cells;
    if (!ok) break;
    // The coarse decompositions depend on the grid alone: made once, kept
    // by the caller across systems (a DMDA per level is collective and slow).
    const size_t l = levels_.size() - 1;
    // Agglomeration (MultigridOptions::gather_cells): below a small level
    // the replica takes over.
    if (levels() > 1 && f.dec->size() > 1 &&
        static_cast<double>(n[0]) * n[1] * n[2] <= static_cast<double>(opt_.gather_cells))
      break;
    if (coarse.levels.size() <= l) coarse.levels.push_back(f.dec->coarsened(1));
    if (!coarse.levels[l]) break;
    Level& c = levels_.emplace_back();
    c.dec = coarse.levels[l].get();
    build_coarse(levels() - 1);
    mark_regular(levels() - 1);
  }
  // (A coarsest grid too large to hold whole on every rank, where the grid
  // does not halve far, keeps the distributed sweeps.)
  const Index3& nc = levels_.back().dec->geometry().cells;
  if (levels_.back().dec->size() > 1 && static_cast<double>(nc[0]) * nc[1] * nc[2] <= kMaxReplicaCells) {
    if (!coarse.replica || coarse.replica->geometry().cells != nc) {
      coarse.replica = std::make_unique<Decomposition>(levels_.back().dec->geometry(), 1, Decomposition::Scope::Self);
      coarse.below = std::make_unique<CoarseGrids>();
    }
    build_replica(*coarse.replica, *coarse.below);
  }
  // The fine faces' coefficients were needed for level 1 only.
  fine_open_ = nullptr;
  fine_fraction_ = {};
  fine_role_ = {};
  for (Level& l : levels_) {
    for (Field& o : l.open) o = {};
    l.frac = {};
  }
}

Multigrid::~Multigrid() = default;

CellRole Multigrid::role_at(const Level& l, int level, long long m) const {
  if (level == 0) return static_cast<CellRole>(fine_role_.data()[m]);
  return static_cast<CellRole>(static_cast<int>(l.role.data()[m]));
}

CellRole Multigrid::role(const Level& l, int level, int i, int j, int k) const {
  return role_at(l, level, level == 0 ? fine_role_.at(i, j, k) : l.role.at(i, j, k));
}

double Multigrid::fraction_at(const Level& l, int level, long long m) const {
  if (level > 0) return l.frac.data()[m];
  return fine_fraction_.data()[m] * (1 / kFractionScale);
}

double Multigrid::fraction(const Level& l, int level, int i, int j, int k) const {
  return fraction_at(l, level, level == 0 ? fine_fraction_.at(i, j, k) : l.frac.at(i, j, k));
}

template <class P>
void Multigrid::scan_runs(Level& l, P&& unknown) {
  const Box3i own = l.dec->owned(Stagger::Cell);
  const Box3i gh = l.dec->ghosted(Stagger::Cell);
  const Index3& n = l.dec->geometry().cells;
  // Along each axis, the first and last owned layer face another rank
  // unless they lie on the wall.
  auto at_border = [&](int a, int v) {
    return (v == own.lo[a] && own.lo[a] > 0) || (v == own.hi[a] - 1 && own.hi[a] < n[a]);
  };
  long long row = 0;
  for (int k = own.lo[2]; k < own.hi[2]; ++k)
    for (int j = own.lo[1]; j < own.hi[1]; ++j)
      for (int i = own.lo[0]; i < own.hi[0];) {
        if (!unknown(i, j, k)) {
          ++i;
          continue;
        }
        const int i0 = i;
        while (i < own.hi[0] && unknown(i, j, k)) ++i;
        const bool edge = k - 1 < gh.lo[2] || k + 1 >= gh.hi[2];
        Run run{static_cast<int>(l.d.at(i0, j, k)),
                static_cast<int>(row),
                static_cast<short>(i0),
                static_cast<short>(j),
                static_cast<short>(k),
                static_cast<short>(i - i0),
                edge};
        run.border = at_border(1, j) || at_border(2, k) || at_border(0, i0) || at_border(0, i - 1);
        l.runs.push_back(run);
        row += i - i0;
      }
  l.cells = row;
}

void Multigrid::list_cells(Level& l, int level) {
  // A coarse cell sealed from its neighbours (d = 0) has no equation; every
  // fine unknown has an open face and so a diagonal, but a replica's fine
  // level is a gathered coarse one, so every level checks.
  scan_runs(l, [&](int i, int j, int k) { return role(l, level, i, j, k) == CellRole::Unknown && l.d(i, j, k) > 0; });
}

void Multigrid::build_coarse(int level) {
  Level& f = levels_[static_cast<size_t>(level - 1)];
  Level& c = levels_[static_cast<size_t>(level)];
  const Decomposition& cd = *c.dec;
  const Box3i own = cd.owned(Stagger::Cell);
  const Box3i gh = cd.ghosted(Stagger::Cell);
  const Index3& n = cd.geometry().cells;
  c.role = cd.make_field(Stagger::Cell, 0.0);
  c.frac = cd.make_field(Stagger::Cell, 0.0);
  for (Field& o : c.open) o = cd.make_field(Stagger::Cell, 0.0);
  // Roles and liquid fractions from the children's (the class comment), and
  // the mean of the 4 fine faces over each coarse face, over 4; the
  // children are owned by this rank on the fine level. Row by row: the 4
  // fine rows of a coarse row's children, and the 8 fine rows of face
  // coefficients its faces average (level 1 from FineOperator::open, a
  // call per row).
  const int width = own.hi[0] - own.lo[0], fi0 = 2 * own.lo[0], fi1 = 2 * own.hi[0];
  std::vector<double> faces(static_cast<size_t>(8 * 2 * width));
  auto face_row = [&](int r, int a, int j, int k) {
    double* out = faces.data() + static_cast<ptrdiff_t>(r) * 2 * width;
    if (level == 1) {
      fine_open_(a, j, k, fi0, fi1, out);
    } else {
      const double* src = f.open[a].data() + f.open[a].at(fi0, j, k);
      std::copy(src, src + 2 * width, out);
    }
    return static_cast<const double*>(out);
  };
  const long long fy = f.d.stride(1), fz = f.d.stride(2);
  for (int K = own.lo[2]; K < own.hi[2]; ++K)
    for (int J = own.lo[1]; J < own.hi[1]; ++J) {
      // Axis a's faces: rows (2J + oy, 2K + oz) of x faces at even i, (2J,
      // 2K + oz) of y faces and (2J + oy, 2K) of z faces at both i of a
      // parent, summed in the order of o = 0..3 with the face's first
      // tangential axis (a + 1) % 3 the fast one.
      const double* fx[4] = {face_row(0, 0, 2 * J, 2 * K), face_row(1, 0, 2 * J + 1, 2 * K),
                             face_row(2, 0, 2 * J, 2 * K + 1), face_row(3, 0, 2 * J + 1, 2 * K + 1)};
      const double* fyr[2] = {face_row(4, 1, 2 * J, 2 * K), face_row(5, 1, 2 * J, 2 * K + 1)};
      const double* fzr[2] = {face_row(6, 2, 2 * J, 2 * K), face_row(7, 2, 2 * J + 1, 2 * K)};
      const long long m0 = f.d.at(fi0, 2 * J, 2 * K);
      const long long cm0 = c.frac.at(own.lo[0], J, K);
      for (int I = own.lo[0], q = 0; I < own.hi[0]; ++I, ++q) {
        bool unknown = false;
        int counted = 0;
        double sum = 0;
        for (int o = 0; o < 8; ++o) {
          const long long m = m0 + 2 * q + (o & 1) + fy * ((o >> 1) & 1) + fz * (o >> 2);
          const CellRole r = role_at(f, level - 1, m);
          if (r == CellRole::None) continue;
          unknown = unknown || r == CellRole::Unknown;
          sum += fraction_at(f, level - 1, m);
          ++counted;
        }
        const double frac = counted > 0 ? sum / counted : 0.0;
        c.frac.data()[cm0 + q] = frac;
        c.role.data()[cm0 + q] = static_cast<double>(
            unknown && frac > 0.5 ? CellRole::Unknown : (counted > 0 ? CellRole::Air : CellRole::None));
        const int e = 2 * q;  // the parent's first child along x in the rows
        c.open[0].data()[cm0 + q] = (fx[0][e] + fx[1][e] + fx[2][e] + fx[3][e]) / 16;
        c.open[1].data()[cm0 + q] = (fyr[0][e] + fyr[1][e] + fyr[0][e + 1] + fyr[1][e + 1]) / 16;
        c.open[2].data()[cm0 + q] = (fzr[0][e] + fzr[0][e + 1] + fzr[1][e] + fzr[1][e + 1]) / 16;
      }
    }
  {
    // The five exchanges in flight together: one neighbour latency, not five.
    decomposition::HaloExchange h[5] = {cd.begin_fill_halo(c.role, 1), cd.begin_fill_halo(c.frac, 1),
                                        cd.begin_fill_halo(c.open[0], 1), cd.begin_fill_halo(c.open[1], 1),
                                        cd.begin_fill_halo(c.open[2], 1)};
    for (decomposition::HaloExchange& x : h) x.finish();
  }
  c.d = cd.make_field(Stagger::Cell, 0.0);
  // The coarse operator is any fixed SPD approximation: its couplings in float.
  c.float_c = true;
  for (auto& ca : c.cf) ca = cd.make_field<float>(Stagger::Cell, 0.0f);
  auto r = [&](int i, int j, int k) { return role(c, level, i, j, k); };
  for_each(gh, [&](int i, int j, int k) {
    if (r(i, j, k) != CellRole::Unknown) return;
    const Index3 p{i, j, k};
    for (int a = 0; a < 3; ++a) {
      Index3 lo = p;
      lo[a] -= 1;
      if (lo[a] >= gh.lo[a] && r(lo[0], lo[1], lo[2]) == CellRole::Unknown)
        c.cf[a](i, j, k) = static_cast<float>(c.open[a](i, j, k));
    }
  });
  for_each(own, [&](int i, int j, int k) {
    if (r(i, j, k) != CellRole::Unknown) return;
    const Index3 p{i, j, k};
    // A face to air: the ghost fluid's c / theta, theta the liquid beyond
    // this cell's centre across the face (class comment).
    auto face = [&](const Index3& nb, double open) {
      const CellRole rn = r(nb[0], nb[1], nb[2]);
      if (rn == CellRole::Unknown) return open;
      if (rn == CellRole::None) return 0.0;
      const double theta = c.frac(i, j, k) - 0.5 + c.frac(nb[0], nb[1], nb[2]);
      return open / std::clamp(theta, opt_.theta_min, 1.0);
    };
    double d = 0;
    for (int a = 0; a < 3; ++a) {
      Index3 lo = p, hi = p;
      lo[a] -= 1;
      hi[a] += 1;
      if (lo[a] >= 0) d += face(lo, c.open[a](i, j, k));
      if (hi[a] < n[a]) d += face(hi, c.open[a](hi[0], hi[1], hi[2]));
    }
    c.d(i, j, k) = d;  // 0: a pocket sealed from its neighbours, left out of the lists
  });
  c.x = cd.make_field(Stagger::Cell, 0.0);
  c.b = cd.make_field(Stagger::Cell, 0.0);
  list_cells(c, level);
}

namespace {
/// The off-diagonal part of a level's stencil, with couplings stored as C
/// (double, or float where the values are floats anyway: see
/// FineOperator::coupling_f).
template <class C>
struct Stencil {
  const C* c[3];
  long long sy, sz;
  /// sum over the neighbours of c x_neighbour, for a cell whose neighbours
  /// all lie in the ghosted box (or wrap to a row whose coupling is 0).
  double sum(const double* x, long long n) const {
    return c[0][n] * x[n - 1] + c[0][n + 1] * x[n + 1] + c[1][n] * x[n - sy] + c[1][n + sy] * x[n + sy] +
           c[2][n] * x[n - sz] + c[2][n + sz] * x[n + sz];
  }
  /// The same for cell (i,j,k) at the ghosted box's first or last z plane,
  /// where some neighbours' linear indices leave the array.
  double edge(const Field& x, int i, int j, int k, long long n) const {
    const Box3i& gh = x.ghosted();
    const int ijk[3] = {i, j, k};
    double s = 0;
    for (int a = 0; a < 3; ++a) {
      const long long st = x.stride(a);
      if (ijk[a] - 1 >= gh.lo[a]) s += c[a][n] * x.data()[n - st];
      if (ijk[a] + 1 < gh.hi[a]) s += c[a][n + st] * x.data()[n + st];
    }
    return s;
  }
};

/// Calls f with the level's stencil in the type its couplings are stored in.
template <class L, class F>
void with_stencil(const L& l, F&& f) {
  const long long sy = l.x.stride(1), sz = l.x.stride(2);
  if (l.float_c)
    f(Stencil<float>{{l.cf[0].data(), l.cf[1].data(), l.cf[2].data()}, sy, sz});
  else
    f(Stencil<double>{{l.c[0].data(), l.c[1].data(), l.c[2].data()}, sy, sz});
}
}  // namespace

void Multigrid::sweep(Level& l, int colour, bool from_zero, SweepHalo refresh) {
  double* x = l.x.data();
  const double* b = l.b.data();
  const double* d = l.d.data();
  // The border runs first: their cells are what the exchange sends, so it
  // can start while the other runs are swept (red-black: this colour reads
  // only the other's values, so the order within a half-sweep is free and
  // the result the same bit for bit).
  decomposition::HaloExchange halo;
  auto pass = [&](const auto& st, bool border) {
    for_runs(l.runs, border, halo, [&](const Run& run) {
      const int first = (colour - (run.i0 + run.j + run.k)) & 1;
      const long long end = run.idx + run.len;
      if (from_zero) {
        for (long long n = run.idx + first; n < end; n += 2) x[n] = b[n] / d[n];
      } else if (!run.edge) {
        for (long long n = run.idx + first; n < end; n += 2) x[n] = (b[n] + st.sum(x, n)) / d[n];
      } else {
        for (int o = first; o < run.len; o += 2) {
          const long long n = run.idx + o;
          x[n] = (b[n] + st.edge(l.x, run.i0 + o, run.j, run.k, n)) / d[n];
        }
      }
    });
  };
  with_stencil(l, [&](const auto& st) {
    pass(st, true);
    if (refresh == SweepHalo::Whole)
      halo = l.dec->begin_fill_halo(l.x, 1);
    else if (refresh == SweepHalo::Faces)
      halo = l.dec->begin_fill_faces(l.x, 1);
    pass(st, false);
    halo.finish();
  });
}

bool Multigrid::corners(const Level& coarse, int level, int i, int j, int k, long long* idx, double* w) const {
  // Trilinear weights per axis: 3/4 from the parent, 1/4 from the parent's
  // neighbour on the child's side. Neumann boundaries take the mirror
  // image: past the domain's wall along an axis the neighbour is the cell
  // on this side (the offset along that axis is dropped), and a corner
  // cell with no role (a solid) gives its weight to the parent. An air
  // corner holds 0 (Dirichlet).
  const Box3i cg = coarse.x.ghosted();
  const int f[3] = {i, j, k};
  int c[3][2];
  for (int a = 0; a < 3; ++a) {
    c[a][0] = f[a] >> 1;
    c[a][1] = c[a][0] + ((f[a] & 1) ? 1 : -1);
    if (c[a][1] < cg.lo[a] || c[a][1] >= cg.hi[a]) c[a][1] = c[a][0];  // the wall (the parent is owned)
  }
  constexpr double wt[2] = {0.75, 0.25};
  const long long parent = coarse.x.at(c[0][0], c[1][0], c[2][0]);
  bool regular = true;
  for (int o = 0; o < 8; ++o) {
    const int ox = o & 1, oy = (o >> 1) & 1, oz = o >> 2;
    const int I = c[0][ox], J = c[1][oy], K = c[2][oz];
    const bool solid = o > 0 && role(coarse, level, I, J, K) == CellRole::None;
    regular = regular && !solid;
    idx[o] = solid ? parent : coarse.x.at(I, J, K);
    w[o] = wt[ox] * wt[oy] * wt[oz];
  }
  return regular;
}

namespace {
/// The linear offsets from a fine cell's parent to its neighbours along y
/// and z in the coarse field (0 past a wall: corners() mirrors there), and
/// along x for fine cell i.
template <class L, class R>
void offsets(const L& coarse, const R& run, long long& dy, long long& dz) {
  const Box3i& cg = coarse.x.ghosted();
  const int nj = (run.j >> 1) + ((run.j & 1) ? 1 : -1), nk = (run.k >> 1) + ((run.k & 1) ? 1 : -1);
  dy = nj < cg.lo[1] || nj >= cg.hi[1] ? 0 : (nj - (run.j >> 1)) * coarse.x.stride(1);
  dz = nk < cg.lo[2] || nk >= cg.hi[2] ? 0 : (nk - (run.k >> 1)) * coarse.x.stride(2);
}
template <class L>
long long x_offset(const L& coarse, int i) {
  const Box3i& cg = coarse.x.ghosted();
  const int ni = (i >> 1) + ((i & 1) ? 1 : -1);
  return ni < cg.lo[0] || ni >= cg.hi[0] ? 0 : ni - (i >> 1);
}

/// Calls f(o, p, dx, dy, dz) for each cell o of a regular run (no solid
/// among its transfer corners): p the parent's linear index in the coarse
/// fields, dx, dy, dz the offsets to the parent's neighbours on the cell's
/// side (0 past a wall). The restriction and the prolongation, which are
/// each other's transpose, both walk the corners this way.
template <class L, class R, class F>
void for_each_child(const L& coarse, const R& run, F&& f) {
  long long dy, dz;
  offsets(coarse, run, dy, dz);
  for (int o = 0; o < run.len; ++o) {
    const int i = run.i0 + o;
    f(o, coarse.x.at(i >> 1, run.j >> 1, run.k >> 1), x_offset(coarse, i), dy, dz);
  }
}
}  // namespace

void Multigrid::mark_regular(int level) {
  Level& f = levels_[static_cast<size_t>(level - 1)];
  const Level& c = levels_[static_cast<size_t>(level)];
  // Without a solid among the coarse cells every fine cell is regular (the
  // walls are mirrored, not solids): the common case, told from the coarse
  // cells alone instead of asking corners() at every fine unknown.
  bool solid = false;
  for_each(c.x.ghosted(), [&](int i, int j, int k) { solid = solid || role(c, level, i, j, k) == CellRole::None; });
  if (!solid) {
    for (Run& run : f.runs) run.regular = true;
    return;
  }
  long long idx[8];
  double w[8];
  std::vector<Run> split;
  split.reserve(f.runs.size());
  for (const Run& run : f.runs) {
    Run cur = run;
    cur.len = 0;
    for (int o = 0; o < run.len; ++o) {
      const bool regular = corners(c, level, run.i0 + o, run.j, run.k, idx, w);
      if (cur.len > 0 && regular != cur.regular) {
        split.push_back(cur);
        cur.idx += cur.len;
        cur.row += cur.len;
        cur.i0 = static_cast<short>(cur.i0 + cur.len);
        cur.len = 0;
      }
      cur.regular = regular;
      ++cur.len;
    }
    split.push_back(cur);
  }
  f.runs = std::move(split);
}

void Multigrid::restrict_to(const Level& fine, Level& coarse, int level) const {
  // R = P^T / 8 exactly (the symmetry CG needs): each fine residual
  // b - A x, computed here and never stored, is pushed to the coarse cells
  // its prolongation reads, the ghost coarse cells' shares then added to
  // their owners.
  coarse.b.fill(0);
  double* b = coarse.b.data();
  const double* x = fine.x.data();
  const double* fb = fine.b.data();
  const double* d = fine.d.data();
  long long idx[8];
  double w[8];
  with_stencil(fine, [&](const auto& st) {
    auto residual = [&](const Run& run, int o) {
      const long long n = run.idx + o;
      const double s = run.edge ? st.edge(fine.x, run.i0 + o, run.j, run.k, n) : st.sum(x, n);
      return fb[n] - (d[n] * x[n] - s);
    };
    for (const Run& run : fine.runs) {
      if (run.regular) {
        for_each_child(coarse, run, [&](int o, long long p, long long dx, long long dy, long long dz) {
          const double rv = residual(run, o) * 0.125;
          const double a = 0.75 * rv, e = 0.25 * rv;  // x weights
          b[p] += 0.5625 * a;
          b[p + dx] += 0.5625 * e;
          b[p + dy] += 0.1875 * a;
          b[p + dx + dy] += 0.1875 * e;
          b[p + dz] += 0.1875 * a;
          b[p + dx + dz] += 0.1875 * e;
          b[p + dy + dz] += 0.0625 * a;
          b[p + dx + dy + dz] += 0.0625 * e;
        });
        continue;
      }
      for (int o = 0; o < run.len; ++o) {
        const double rv = residual(run, o) * 0.125;
        corners(coarse, level, run.i0 + o, run.j, run.k, idx, w);
        for (int c = 0; c < 8; ++c) b[idx[c]] += w[c] * rv;
      }
    }
  });
  coarse.dec->sum_halo(coarse.b, 1);
}

void Multigrid::prolong_from(const Level& coarse, Level& fine, int level) const {
  // P: trilinear from the coarse cells (corners()), the coarse x's halo filled.
  const double* x = coarse.x.data();
  long long idx[8];
  double w[8];
  double* xf = fine.x.data();
  for (const Run& run : fine.runs) {
    if (run.regular) {
      for_each_child(coarse, run, [&](int o, long long p, long long dx, long long dy, long long dz) {
        // y-z weights 9/16, 3/16, 3/16, 1/16 of (3/4 x_p + 1/4 x_p+dx).
        auto line = [&](long long q) { return 0.75 * x[q] + 0.25 * x[q + dx]; };
        xf[run.idx + o] += 0.5625 * line(p) + 0.1875 * (line(p + dy) + line(p + dz)) + 0.0625 * line(p + dy + dz);
      });
      continue;
    }
    for (int o = 0; o < run.len; ++o) {
      corners(coarse, level, run.i0 + o, run.j, run.k, idx, w);
      double s = 0;
      for (int c = 0; c < 8; ++c) s += w[c] * x[idx[c]];
      xf[run.idx + o] += s;
    }
  }
  fine.dec->fill_faces(fine.x, 1);  // the post-sweeps read the faces only
}

void Multigrid::build_replica(const Decomposition& grid, CoarseGrids& below) {
  // Every rank sends, for each owned cell in for_each order: its role,
  // diagonal, 3 couplings, 3 face coefficients and the liquid fraction; the
  // receivers place them by walking each rank's owned box in the same
  // order. The listed unknowns among them come in run order, the order of
  // the right-hand side gathered each cycle.
  const int level = levels() - 1;
  const Level& l = levels_.back();
  const Box3i own = l.dec->owned(Stagger::Cell);
  constexpr int kWords = 9;
  std::vector<char> mine(static_cast<size_t>(own.volume()) * kWords * sizeof(double));
  char* at = mine.data();
  auto put = [&](double v) {
    std::memcpy(at, &v, sizeof v);
    at += sizeof v;
  };
  for_each(own, [&](int i, int j, int k) {
    const long long m = l.d.at(i, j, k);
    put(static_cast<double>(role(l, level, i, j, k)));
    put(l.d.data()[m]);
    for (int a = 0; a < 3; ++a) put(l.float_c ? l.cf[a].data()[m] : l.c[a].data()[m]);
    for (int a = 0; a < 3; ++a) {
      double o;
      if (level == 0)
        fine_open_(a, j, k, i, i + 1, &o);
      else
        o = l.open[a].data()[m];
      put(o);
    }
    put(fraction(l, level, i, j, k));
  });
  std::vector<int> counts(static_cast<size_t>(l.dec->size()));
  for (int rank = 0; rank < l.dec->size(); ++rank)
    counts[static_cast<size_t>(rank)] =
        static_cast<int>(l.dec->owned_by(rank, Stagger::Cell).volume() * kWords * sizeof(double));
  const std::vector<char> all = l.dec->allgather(mine, counts);
  FineOperator op;
  op.diag = grid.make_field(Stagger::Cell, 0.0);
  for (Field& c : op.coupling) c = grid.make_field(Stagger::Cell, 0.0);
  op.role = grid.make_field<char>(Stagger::Cell, 0);
  op.fraction = grid.make_field<unsigned char>(Stagger::Cell, 0);
  auto open = std::make_shared<std::array<Field, 3>>();
  for (Field& o : *open) o = grid.make_field(Stagger::Cell, 0.0);
  if (all.size() != static_cast<size_t>(grid.owned(Stagger::Cell).volume()) * kWords * sizeof(double))
    throw std::logic_error("multigrid: the gathered level does not cover the grid");
  replica_cells_.clear();
  replica_counts_.assign(static_cast<size_t>(l.dec->size()), 0);
  const char* from = all.data();
  for (int rank = 0; rank < l.dec->size(); ++rank)
    for_each(l.dec->owned_by(rank, Stagger::Cell), [&](int i, int j, int k) {
      double v[kWords];
      std::memcpy(v, from, sizeof v);
      from += sizeof v;
      const long long m = op.diag.at(i, j, k);
      const auto r = static_cast<CellRole>(static_cast<int>(v[0]));
      op.role.data()[m] = static_cast<char>(r);
      op.diag.data()[m] = v[1];
      for (int a = 0; a < 3; ++a) op.coupling[a].data()[m] = v[2 + a];
      for (int a = 0; a < 3; ++a) (*open)[a].data()[m] = v[5 + a];
      op.fraction.data()[m] = static_cast<unsigned char>(std::lround(v[8] * kFractionScale));
      if (r == CellRole::Unknown && v[1] > 0) {  // a listed unknown (list_cells)
        replica_cells_.push_back(m);
        replica_counts_[static_cast<size_t>(rank)] += sizeof(double);
      }
    });
  op.open = [open](int a, int j, int k, int i0, int i1, double* out) {
    const double* src = (*open)[a].data() + (*open)[a].at(i0, j, k);
    std::copy(src, src + (i1 - i0), out);
  };
  replica_ = std::make_unique<Multigrid>(grid, std::move(op), below, opt_);
}

void Multigrid::sweep_coarsest(Level& l) {
  int sweeps = opt_.coarse_sweeps;
  if (sweeps <= 0) {
    // Twice the largest extent, at most 16: where the levels stop early
    // (odd extents per rank, e.g. 180^3 on 2 ranks stops at 90^3), the
    // coarsest level is large, and the paper's stirring box took 8-10
    // iterations with 180 sweeps or 32 and 10-11 with 16, in a quarter of
    // the time of 180 (13-14 with 8).
    const Index3& n = l.dec->geometry().cells;
    sweeps = std::min(16, 2 * std::max({n[0], n[1], n[2]}));
  }
  for (int s = 0; s < sweeps; ++s) {
    sweep(l, 0, s == 0);
    sweep(l, 1);
  }
  for (int s = 0; s < sweeps; ++s) {
    sweep(l, 1);
    sweep(l, 0, false, s + 1 == sweeps ? SweepHalo::Whole : SweepHalo::Faces);
  }
}

void Multigrid::solve_coarsest(Level& l) {
  if (!replica_) {
    sweep_coarsest(l);
    return;
  }
  Level& r = replica_->levels_[0];
  std::vector<char> mine(static_cast<size_t>(l.cells) * sizeof(double));
  double* bm = reinterpret_cast<double*>(mine.data());
  for (const Run& run : l.runs) bm = std::copy(l.b.data() + run.idx, l.b.data() + run.idx + run.len, bm);
  const std::vector<char> all = l.dec->allgather(mine, replica_counts_);
  const double* ba = reinterpret_cast<const double*>(all.data());
  for (size_t q = 0; q < replica_cells_.size(); ++q) r.b.data()[replica_cells_[q]] = ba[q];
  replica_->vcycle(0);
  // The owned cells and the halo: the transfers read both.
  for_each(l.x.ghosted(), [&](int i, int j, int k) { l.x(i, j, k) = r.x(i, j, k); });
}

void Multigrid::vcycle(int level) {
  Level& l = levels_[static_cast<size_t>(level)];
  if (level + 1 == levels()) {
    solve_coarsest(l);
    return;
  }
  for (int s = 0; s < opt_.sweeps; ++s) {
    sweep(l, 0, s == 0);
    sweep(l, 1);
  }
  Level& c = levels_[static_cast<size_t>(level + 1)];
  restrict_to(l, c, level + 1);
  vcycle(level + 1);
  prolong_from(c, l, level + 1);
  for (int s = 0; s < opt_.sweeps; ++s) {
    sweep(l, 1);
    const bool last = s + 1 == opt_.sweeps;
    sweep(l, 0, false, !last ? SweepHalo::Faces : (level > 0 ? SweepHalo::Whole : SweepHalo::None));
  }
}

void Multigrid::apply(const double* x, double* y) {
  Level& l = levels_[0];
  double* xx = l.x.data();
  for (const Run& run : l.runs) std::copy(x + run.row, x + run.row + run.len, xx + run.idx);
  const double* d = l.d.data();
  decomposition::HaloExchange halo;
  auto rows = [&](const auto& st, bool border) {
    for_runs(l.runs, border, halo, [&](const Run& run) {
      for (int o = 0; o < run.len; ++o) {
        const long long n = run.idx + o;
        const double s = run.edge ? st.edge(l.x, run.i0 + o, run.j, run.k, n) : st.sum(xx, n);
        y[run.row + o] = d[n] * xx[n] - s;
      }
    });
  };
  // The 7-point stencil reads the face neighbours' ghosts at the border
  // runs only: the others are done while their values travel.
  halo = l.dec->begin_fill_faces(l.x, 1);
  with_stencil(l, [&](const auto& st) { rows(st, false); });
  halo.finish();
  with_stencil(l, [&](const auto& st) { rows(st, true); });
}

void Multigrid::precondition(const double* r, double* z) {
  Level& l = levels_[0];
  for (const Run& run : l.runs) std::copy(r + run.row, r + run.row + run.len, l.b.data() + run.idx);
  vcycle(0);
  for (const Run& run : l.runs) std::copy(l.x.data() + run.idx, l.x.data() + run.idx + run.len, z + run.row);
}

}  // namespace ghostflip::pressure
