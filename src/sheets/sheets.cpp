#include "src/sheets/sheets.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <numeric>
#include <set>
#include <stdexcept>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "src/core/compensated_sum.hpp"
#include "src/core/simd.hpp"
#include "src/particles/neighbour_grid.hpp"
#include "src/sheets/moments.hpp"
#include "src/sheets/support.hpp"

namespace ghostflip::sheets {

using core::Box3i;
using core::floor_int;
using core::Phase;
using grid::Stagger;
using particles::NeighbourGrid;

namespace {

/// The owned particles followed by their halo copies, under one index j.
/// A halo carries the owner's attributes in the same order
/// (Decomposition::gather_halo_particles), so a handle of the owned
/// particles reads the halo copies too.
struct Points {
  const Particles& own;
  const Particles& halo;
  Attribute density_mass;  ///< the mass that Eq. 11 uses (ghost mass); empty: the stored mass
  std::vector<const Vec3*> pos;
  Points(const Particles& o, const Particles& h, Attribute dmass) : own(o), halo(h), density_mass(dmass) {
    pos.reserve(o.size() + h.size());
    for (const Vec3& x : o.position) pos.push_back(&x);
    for (const Vec3& x : h.position) pos.push_back(&x);
  }
  size_t size() const { return pos.size(); }
  const Vec3& x(size_t j) const { return *pos[j]; }
  const Vec3& v(size_t j) const { return j < own.size() ? own.velocity[j] : halo.velocity[j - own.size()]; }
  double m(size_t j) const { return j < own.size() ? own.mass[j] : halo.mass[j - own.size()]; }
  /// The mass in the density (Eq. 11): m_G when the ghost-mass stage runs.
  double dm(size_t j) const { return density_mass ? attr(density_mass, j) : m(j); }
  std::int64_t id(size_t j) const { return j < own.size() ? own.id[j] : halo.id[j - own.size()]; }
  double attr(Attribute a, size_t j) const { return j < own.size() ? own[a][j] : halo[a][j - own.size()]; }
};

template <class T>
void append(std::vector<char>& buf, const T& v) {
  const size_t o = buf.size();
  buf.resize(o + sizeof(T));
  std::memcpy(buf.data() + o, &v, sizeof(T));
}
template <class T>
std::vector<T> unpack(const std::vector<char>& buf) {
  std::vector<T> out(buf.size() / sizeof(T));
  if (!out.empty()) std::memcpy(out.data(), buf.data(), out.size() * sizeof(T));
  return out;
}

/// Membership of particle ids in a small set, by a bitmap over the set's id
/// range: the passes below test every particle against the few ids that a
/// removal or insertion names, and a hash lookup per particle would cost more
/// than the rest of those passes.
class IdSet {
 public:
  template <class It>
  IdSet(It first, It last) {
    for (It it = first; it != last; ++it)
      if (*it >= 0) {
        lo_ = std::min(lo_, *it);
        hi_ = std::max(hi_, *it);
      }
    if (lo_ <= hi_) {
      bits_.assign(static_cast<size_t>(hi_ - lo_ + 1), false);
      for (It it = first; it != last; ++it)
        if (*it >= 0) bits_[static_cast<size_t>(*it - lo_)] = true;
    }
  }
  bool contains(std::int64_t id) const { return id >= lo_ && id <= hi_ && bits_[static_cast<size_t>(id - lo_)]; }

 private:
  std::int64_t lo_ = INT64_MAX, hi_ = -1;
  std::vector<bool> bits_;
};

}  // namespace

/// A candidate midpoint (Eq. 5-7) with what the selection and insertion need.
struct SheetStage::Candidate {
  Vec3 m, pa, pb, ua, ub;
  double rho = 0, ma = 0, mb = 0;
  std::int64_t ia = 0, ib = 0;
};

SheetParams parse_sheets(const config::Table* t) {
  SheetParams q;
  if (!t) return q;
  q.alpha1 =
      t->number("alpha1", q.alpha1, config::positive(10), "W_smooth radius of covariance and density, units of d0");
  q.alpha2 = t->number("alpha2", q.alpha2, config::positive(1), "thin when sigma3 <= alpha2 sigma1");
  q.alpha4 = t->number("alpha4", q.alpha4, config::positive(q.alpha1), "maximum pair distance, units of d0, <= alpha1");
  q.alpha3 = t->number("alpha3", q.alpha3, config::positive(q.alpha4),
                       "minimum pair distance and empty radius of a candidate, units of d0, <= alpha4");
  q.alpha6 = t->number("alpha6", q.alpha6, config::positive(100), "removal density threshold, times rho0");
  q.alpha7 = t->number("alpha7", q.alpha7, config::positive(q.alpha3), "removal distance, units of d0, <= alpha3");
  q.removal_both =
      t->string("removal", "either", "\"either\" (Eq. 13 or Eq. 14) or \"both\"", {"either", "both"}) == "both";
  q.max_particles = t->integer("max_particles", 0, 0, 1LL << 40, "particle budget, 0 = none");
  return q;
}

SheetStage::SheetStage(const SheetParams& params, const stage::Constants& constants, const Decomposition& dec,
                       Particles& p)
    : dec_(dec), prm_(params), d0_(constants.d0), dx_(constants.grid.dx), m0_(constants.m0()) {
  thin_ = p.add("thin");
  ratio_ = p.add("sigma_ratio");
  inserted_ = p.add("inserted");
  src_a_ = p.add("source_a");
  src_b_ = p.add("source_b");
  share_ = p.add("share_a");
  std::fill(p[src_a_].begin(), p[src_a_].end(), -1.0);
  std::fill(p[src_b_].begin(), p[src_b_].end(), -1.0);
  // rho0: Eq. 11 at a particle of the seeded lattice (spacing d0, mass m0).
  const double h = prm_.alpha1 * d0_;
  const int R = static_cast<int>(std::ceil(prm_.alpha1));
  for (int c = -R; c <= R; ++c)
    for (int b = -R; b <= R; ++b)
      for (int a = -R; a <= R; ++a) rho0_ += m0_ * w_smooth(d0_ * d0_ * (a * a + b * b + c * c), h);
  long long maxid = -1;
  for (auto id : p.id) maxid = std::max<long long>(maxid, id);
  next_id_ = dec.max(maxid) + 1;
}

namespace {

/// A lower bound on sigma3/sigma1 without eigenvalues: with m = trace/3 and
/// S = |C - m I|_F^2, every eigenvalue lies within sqrt(2 S / 3) of m (the
/// Laguerre-Samuelson inequality for n = 3), so sigma3/sigma1 >= (m - q) /
/// (m + q). It decides "not thin" for the near-isotropic majority.
double stretch_ratio_bound(const Eigen::Matrix3d& C) {
  const double m = C.trace() / 3;
  const double q = std::sqrt(2.0 / 3.0 * (C - m * Eigen::Matrix3d::Identity()).squaredNorm());
  return m + q > 0 ? (m - q) / (m + q) : 1.0;
}

}  // namespace

/// The particles a run sees (owned, then halo copies, under one index) and a
/// grid of half-kernel buckets over them, built once per run.
struct SheetStage::Neighbours {
  Points pts;
  NeighbourGrid grid;
  Neighbours(const Particles& own, const Particles& halo, Attribute dmass, double h)
      : pts(own, halo, dmass), grid(pts.pos, 0.5 * h) {}
};

namespace {
/// Index of the cell holding x in box (x fastest), -1 outside it.
long long box_cell(const Vec3& x, const Box3i& box, double dx) {
  long long c = 0, stride = 1;
  for (int a = 0; a < 3; ++a) {
    const int ca = floor_int(x[a] / dx);
    if (ca < box.lo[a] || ca >= box.hi[a]) return -1;
    c += (ca - box.lo[a]) * stride;
    stride *= box.extent(a);
  }
  return c;
}
}  // namespace

std::vector<unsigned char> SheetStage::interior_cells(const Neighbours& nb, Box3i& box) const {
  // The occupancy of the owned cells and R around them, eroded by a cube of
  // R cells, axis by axis: a cell stays when the 2R+1 cells centred on it
  // along each axis all hold a particle.
  const int R = static_cast<int>(std::ceil(prm_.alpha1 * d0_ / dx_));
  // Only the cells within R of a point matter: a particle's cell reads the
  // cells within R of it, and the cells the erosion clears, those within R
  // of the box's sides, then hold no particle. (At 0.5 s the stirring box's
  // particles reach 69 of its 180 cells' height.)
  box = dec_.owned(Stagger::Cell)
            .grown(R)
            .clipped_to(core::cells_spanning(nb.grid.lower(), nb.grid.upper(), dx_).grown(R));
  const long long ext[3] = {box.extent(0), box.extent(1), box.extent(2)};
  const long long stride[3] = {1, ext[0], ext[0] * ext[1]};
  std::vector<unsigned char> interior(static_cast<size_t>(box.volume()), 0);
  for (const Vec3* x : nb.pts.pos)
    if (const long long c = box_cell(*x, box, dx_); c >= 0) interior[c] = 1;
  if (solids_) {
    // The walls and solids stand for liquid at rest (the support of
    // anisotropy()), so a cell beyond a wall or whose centre is inside a
    // solid is as full as one that holds a particle. (Near the walls this
    // settles about half the particles that the sums took at 64^3 in the
    // dam break.)
    const grid::Index3& n = dec_.geometry().cells;
    // A centre inside a solid lies in the solids' bounding box: the distance
    // only there (the paper's stirring box evaluated it at every empty cell
    // of the box, 3 million per rank per substep).
    const Box3i near = solids_->node_range(dx_, 0, box);
    for (long long k = 0; k < ext[2]; ++k)
      for (long long j = 0; j < ext[1]; ++j)
        for (long long i = 0; i < ext[0]; ++i) {
          unsigned char& full = interior[i + ext[0] * (j + ext[1] * k)];
          const long long g[3] = {box.lo[0] + i, box.lo[1] + j, box.lo[2] + k};
          for (int a = 0; a < 3; ++a) full = full || g[a] < 0 || g[a] >= n[a];
          if (!full && near.contains(static_cast<int>(g[0]), static_cast<int>(g[1]), static_cast<int>(g[2])) &&
              solids_->has_solids())
            full = solids_->solid_distance({(g[0] + 0.5) * dx_, (g[1] + 0.5) * dx_, (g[2] + 0.5) * dx_}) < 0;
        }
  }
  // Along each line, the run of full cells ending at t + R decides cell t
  // (kept when it is at least 2R + 1 long): one pass per line.
  std::vector<unsigned char> tmp(interior.size(), 0);
  for (int a = 0; a < 3; ++a) {
    const int b = (a + 1) % 3, e = (a + 2) % 3;
    for (long long q = 0; q < ext[e]; ++q)
      for (long long r = 0; r < ext[b]; ++r) {
        const long long base = q * stride[e] + r * stride[b];
        long long run = 0;
        for (long long t = 0; t < ext[a]; ++t) {
          run = interior[base + t * stride[a]] ? run + 1 : 0;
          if (t >= 2 * R) tmp[base + (t - R) * stride[a]] = run >= 2 * R + 1;
        }
        for (long long t = 0; t < std::min<long long>(R, ext[a]); ++t) tmp[base + t * stride[a]] = 0;
        for (long long t = std::max<long long>(0, ext[a] - R); t < ext[a]; ++t) tmp[base + t * stride[a]] = 0;
      }
    interior.swap(tmp);
  }
  return interior;
}

namespace {
/// Single-precision copies of a neighbour grid's points relative to one
/// origin o, made once per pass: a bucket's neighbours are then gathered by
/// plain copies. A coordinate carries an error of at most 2^-24 E (E = the
/// extent of this rank's points), i.e. 2^-23 E/h relative to the kernel
/// radius in a difference; the margin argument of anisotropy() holds while
/// E/h <= 512 (error < 6e-5 h), else `single` is false and every particle
/// takes the double path.
struct SinglePrecision {
  std::vector<float> x, y, z, m;
  bool single = false;
  SinglePrecision(const NeighbourGrid& grid, const std::vector<double>& mass, double h) {
    const size_t np = mass.size();
    const double *X = grid.coordinate(0), *Y = grid.coordinate(1), *Z = grid.coordinate(2);
    Vec3 o, top;
    if (np > 0) o = top = grid.sorted(0);
    for (size_t s = 0; s < np; ++s)
      for (int a = 0; a < 3; ++a) {
        o[a] = std::min(o[a], grid.coordinate(a)[s]);
        top[a] = std::max(top[a], grid.coordinate(a)[s]);
      }
    single = std::max({top.x - o.x, top.y - o.y, top.z - o.z}) <= 512 * h;
    x.resize(np);
    y.resize(np);
    z.resize(np);
    m.resize(np);
    for (size_t s = 0; s < np; ++s) {
      x[s] = static_cast<float>(X[s] - o.x);
      y[s] = static_cast<float>(Y[s] - o.y);
      z[s] = static_cast<float>(Z[s] - o.z);
      m[s] = static_cast<float>(mass[s]);
    }
  }
  /// The copies of the slots in `runs`, concatenated into gx, gy, gz, gm.
  size_t gather(const std::vector<std::pair<unsigned, unsigned>>& runs, std::vector<float>& gx, std::vector<float>& gy,
                std::vector<float>& gz, std::vector<float>& gm) const {
    size_t n = 0;
    for (const auto& [s0, s1] : runs) n += s1 - s0;
    gx.resize(n);
    gy.resize(n);
    gz.resize(n);
    gm.resize(n);
    n = 0;
    for (const auto& [s0, s1] : runs) {
      std::copy(x.begin() + s0, x.begin() + s1, gx.begin() + n);
      std::copy(y.begin() + s0, y.begin() + s1, gy.begin() + n);
      std::copy(z.begin() + s0, z.begin() + s1, gz.begin() + n);
      std::copy(m.begin() + s0, m.begin() + s1, gm.begin() + n);
      n += s1 - s0;
    }
    return n;
  }
};
}  // namespace

std::vector<char> SheetStage::settle_interior(Particles& p, const Neighbours& nb) {
  // Interior shortcut: a particle whose kernel ball lies in cells that all
  // hold particles is inside the bulk, where the neighbourhood is full and
  // isotropic: not thin (ratio 1). Its density is only needed for removal
  // (Eq. 13), so it is computed for inserted particles only. This skips the
  // O(alpha1^3) neighbour sum for the bulk, which is most of the liquid.
  auto& thin = p[thin_];
  auto& ratio = p[ratio_];
  const auto& inserted = p[inserted_];
  Box3i box;
  const std::vector<unsigned char> interior = interior_cells(nb, box);
  std::vector<char> need(p.size(), 0);
  for (size_t i = 0; i < p.size(); ++i) {
    const long long c = box_cell(p.position[i], box, dx_);
    if (inserted[i] == 0 && c >= 0 && interior[c]) {
      ratio[i] = 1.0;
      thin[i] = 0.0;
      density_[i] = rho0_;
    } else {
      need[i] = 1;
    }
  }
  return need;
}

// After the bulk shortcut (settle_interior), bucket by bucket (half-radius
// buckets): the neighbours of a bucket are gathered once and serve every
// particle in it, in single precision (twice the SIMD lanes). Single precision decides only where it
// cannot change the answer: with sums of n <~ 10^3 terms the moments carry
// a relative error below n 2^-24 ~ 6e-5, the coordinates one below
// 2^-23 E/h (E/h <= 512, SinglePrecision), and the ratio, after the mean is
// removed (sigma1 >= trace/3, E|d|^2 <= 3 trace for a neighbourhood whose
// ratio is near alpha2), an error below 10 x their sum ~ 1e-3 (measured:
// 3e-6, test FlagsMatchDirectEvaluation). A particle whose single-precision
// ratio lies within 2e-3 of alpha2 is recomputed in double, and so is an
// inserted particle whose density is near the removal threshold (Eq. 13):
// within 1e-4 rho0 of alpha6 rho0, several times the worst-case
// single-precision error n 2^-24 rho of n <~ 10^3 positive terms. The thin
// flags and the removals are therefore those of the double computation;
// the densities and ratios carry ~1e-5 relative error.
void SheetStage::anisotropy(Particles& p, const Neighbours& nb, bool exact_ratio) {
  // Eq. 1-4: weighted mean and covariance of the neighbours under W_smooth of
  // radius alpha1 d0, then its eigenvalues sigma1 >= sigma2 >= sigma3; the
  // covariance is taken about the weighted mean (Eq. 2). Eq. 11: density.
  const double h = prm_.alpha1 * d0_;
  const NeighbourGrid& grid = nb.grid;
  density_.assign(p.size(), 0.0);
  auto& thin = p[thin_];
  auto& ratio = p[ratio_];
  const auto& inserted = p[inserted_];
  const std::vector<char> need = interior_shortcut_ ? settle_interior(p, nb) : std::vector<char>(p.size(), 1);
  // The others, bucket by bucket, in single precision where that cannot
  // change the answer (see above).
  const double inv_h2 = 1.0 / (h * h);
  const float inv_h2f = static_cast<float>(inv_h2);
  std::vector<double> mass(nb.pts.size());
  for (unsigned s = 0; s < nb.pts.size(); ++s) mass[s] = nb.pts.dm(grid.index(s));
  const double *X = grid.coordinate(0), *Y = grid.coordinate(1), *Z = grid.coordinate(2);
  const SinglePrecision f(grid, mass, h);
  std::vector<float> gx, gy, gz, gm;
  std::vector<std::pair<unsigned, unsigned>> runs;
  auto exact = [&](unsigned s) {  // double precision, straight from the grid's arrays
    Moments mo;
    const Vec3 xi = grid.sorted(s);
    for (const auto& [s0, s1] : runs) accumulate(mo, X + s0, Y + s0, Z + s0, mass.data() + s0, s1 - s0, xi, inv_h2);
    return mo;
  };
  // The liquid the solids and walls stand for (sheets/support.hpp), in both
  // precisions' sums: a film on a wall has a full neighbourhood on that side.
  std::vector<Plane> planes;
  auto support = [&](size_t i, Moments& mo) {
    if (!solids_) return;
    planes.clear();
    solids_->support_planes(p.position[i], h, [&](double d, const Vec3& nrm) { planes.push_back({d, nrm}); });
    add_support(mo, planes, h, d0_, m0_);
  };
  constexpr double margin = 2e-3;
  const NeighbourGrid::Stencil near = grid.stencil(h);
  for (size_t c = 0; c < grid.buckets(); ++c) {
    bool any = false;
    for (unsigned s = grid.begin(c); s < grid.end(c) && !any; ++s)
      any = grid.index(s) < p.size() && need[grid.index(s)];
    if (!any) continue;
    runs.clear();
    grid.near_bucket(c, near, [&](unsigned s0, unsigned s1) { runs.emplace_back(s0, s1); });
    const size_t n = f.single ? f.gather(runs, gx, gy, gz, gm) : 0;
    for (unsigned s = grid.begin(c); s < grid.end(c); ++s) {
      const size_t i = grid.index(s);
      if (i >= p.size() || !need[i]) continue;
      Moments mo;
      double r = 0;
      if (f.single) {
        accumulate(mo, gx.data(), gy.data(), gz.data(), gm.data(), n, f.x[s], f.y[s], f.z[s], inv_h2f);
        support(i, mo);
        if (mo.ws <= 0) {
          r = 1.0;
        } else {
          const Eigen::Matrix3d C = covariance(mo);
          // Without an output to show the ratio, a bound that clears alpha2
          // settles the flag (the bound is what sigma_ratio then holds).
          r = exact_ratio ? -1.0 : stretch_ratio_bound(C);
          if (r < prm_.alpha2 + margin) r = stretch_ratio(C);
        }
      }
      const bool near_eq13 = inserted[i] != 0 && std::abs(mo.rho - prm_.alpha6 * rho0_) < 1e-4 * rho0_;
      if (!f.single || near_eq13 || std::abs(r - prm_.alpha2) < margin) {
        mo = exact(s);
        support(i, mo);
        r = stretch_ratio(mo);
      }
      density_[i] = mo.rho;
      ratio[i] = r;
      thin[i] = ratio[i] <= prm_.alpha2 ? 1.0 : 0.0;
    }
  }
}

long long SheetStage::remove(Particles& p, const Neighbours& nb, std::vector<char>& dead) {
  // Eq. 13: rho > alpha6 rho0 and no longer thin; Eq. 14: closer than
  // alpha7 d0 to another particle (of two close inserted particles only the
  // newer one goes, so one stays). The mass goes back to the sources; when
  // neither exists any more (they were inserted particles removed before),
  // to the nearest seeded particle within alpha1 d0, so that no inserted
  // particle outlives its purpose for want of a source.
  const auto& inserted = p[inserted_];
  const Points& pts = nb.pts;
  dead.assign(pts.size(), 0);
  const double h7 = prm_.alpha7 * d0_;
  struct Removal {
    std::int64_t id, a, b, near;  // near: the nearest seeded particle within alpha1 d0, or -1
    double m, share;
  };
  const double h1 = prm_.alpha1 * d0_;
  std::vector<char> mine;
  for (size_t i = 0; i < p.size(); ++i) {
    if (inserted[i] == 0) continue;
    const bool eq13 = density_[i] > prm_.alpha6 * rho0_ && p[ratio_][i] >= prm_.alpha2;
    bool eq14 = false;
    nb.grid.query(p.position[i], h7, [&](unsigned j, double d2) {
      if (j == i || d2 >= h7 * h7) return;  // Eq. 14 is strict
      if (pts.attr(inserted_, j) == 0 || pts.id(j) < p.id[i]) eq14 = true;
    });
    if (!(prm_.removal_both ? (eq13 && eq14) : (eq13 || eq14))) continue;
    std::int64_t near = -1;
    double best = 1e300;
    nb.grid.query(p.position[i], h1, [&](unsigned j, double d2) {
      if (pts.attr(inserted_, j) != 0) return;
      if (d2 < best || (d2 == best && pts.id(j) < near)) {
        best = d2;
        near = pts.id(j);
      }
    });
    append(mine, Removal{p.id[i], static_cast<std::int64_t>(p[src_a_][i]), static_cast<std::int64_t>(p[src_b_][i]),
                         near, p.mass[i], p[share_][i]});
  }
  auto all = unpack<Removal>(dec_.allgather(mine));
  if (all.empty()) return 0;
  std::sort(all.begin(), all.end(), [](const Removal& x, const Removal& y) { return x.id < y.id; });
  // Which sources still exist (anywhere) and are not being removed now. Only
  // the ids named by a removal are looked up.
  std::unordered_set<std::int64_t> removing, wanted;
  for (const auto& r : all) {
    removing.insert(r.id);
    wanted.insert(r.id);
    wanted.insert(r.a);
    wanted.insert(r.b);
    wanted.insert(r.near);
  }
  std::unordered_map<std::int64_t, size_t> local;
  {
    const IdSet w(wanted.begin(), wanted.end());
    for (size_t i = 0; i < p.size(); ++i)
      if (w.contains(p.id[i])) local.emplace(p.id[i], i);
  }
  std::vector<long long> found(3 * all.size(), 0);
  for (size_t k = 0; k < all.size(); ++k) {
    found[3 * k] = all[k].a >= 0 && local.count(all[k].a) && !removing.count(all[k].a);
    found[3 * k + 1] = all[k].b >= 0 && local.count(all[k].b) && !removing.count(all[k].b);
    found[3 * k + 2] = all[k].near >= 0 && local.count(all[k].near);
  }
  dec_.sum(found.data(), static_cast<int>(found.size()));
  std::unordered_set<std::int64_t> gone;
  long long removed = 0;
  for (size_t k = 0; k < all.size(); ++k) {
    const auto& r = all[k];
    const bool a_ok = found[3 * k] > 0, b_ok = found[3 * k + 1] > 0, near_ok = found[3 * k + 2] > 0;
    if (!a_ok && !b_ok && !near_ok) continue;  // nowhere to return the mass: keep the particle
    const double to_a = a_ok && b_ok ? r.m * r.share : (a_ok ? r.m : 0.0);
    const double to_b = a_ok && b_ok ? r.m - to_a : (b_ok ? r.m : 0.0);
    if (a_ok && local.count(r.a)) p.mass[local[r.a]] += to_a;
    if (b_ok && local.count(r.b)) p.mass[local[r.b]] += to_b;
    if (!a_ok && !b_ok && local.count(r.near)) p.mass[local[r.near]] += r.m;
    gone.insert(r.id);
    ++removed;
  }
  const IdSet g(gone.begin(), gone.end());
  for (size_t j = 0; j < pts.size(); ++j) dead[j] = g.contains(pts.id(j));  // owned and halo copies
  return removed;
}

namespace {
/// The thin particles that may start a pair whose midpoint this rank owns,
/// with a grid of half-alpha4 buckets over them and, in that grid's slot
/// order, their ids and velocities (one array per axis). Eq. 5 and 7 pair
/// thin particles only: a grid over those (a few percent of the liquid)
/// finds the pairs.
struct ThinPairs {
  std::vector<unsigned> index;  ///< the point (owned + halo index) of each thin particle
  std::vector<const Vec3*> pos;
  NeighbourGrid grid;
  std::vector<std::int64_t> id;
  std::vector<double> vx, vy, vz;

  ThinPairs(const Points& pts, const Particles& own, const Particles& halo, Attribute thin,
            const std::vector<char>& dead, std::pair<Vec3, Vec3> region, double h4)
      : grid(collect(pts, own, halo, thin, dead, region), 0.5 * h4) {
    const size_t nt = index.size();
    id.resize(nt);
    vx.resize(nt);
    vy.resize(nt);
    vz.resize(nt);
    for (unsigned s = 0; s < nt; ++s) {
      const unsigned j = index[grid.index(s)];
      id[s] = pts.id(j);
      vx[s] = pts.v(j).x;
      vy[s] = pts.v(j).y;
      vz[s] = pts.v(j).z;
    }
  }

  /// Every unordered pair (sa, sb) once that passes Eq. 5 (within alpha4
  /// d0, and at least 2 alpha3 d0 apart: closer pairs have their own
  /// particles within alpha3 d0 of the midpoint, so Eq. 6 rejects them; the
  /// margin keeps the boundary case for the full test) and Eq. 7 (moving
  /// apart): f(sa, sb, close), close listing the thin partners of sa within
  /// alpha3 d0 + alpha4 d0 / 2 (where a particle can fill the midpoint of a
  /// pair of sa). Bucket by bucket, the partners in the slots after sa's own
  /// among the buckets within alpha4 d0; Eq. 5 and 7 are evaluated over a
  /// whole run without branches (they vectorise), and the passing and the
  /// close partners compacted without branches (a branch per partner would
  /// mispredict often).
  template <class F>
  void for_each_pair(double h3, double h4, F&& f) const {
    const double *TX = grid.coordinate(0), *TY = grid.coordinate(1), *TZ = grid.coordinate(2);
    const double d2_min = 4 * h3 * h3 * (1 - 1e-9), d2_max = h4 * h4;
    const double d2_close = (h3 + 0.5 * h4) * (h3 + 0.5 * h4);
    std::vector<std::pair<unsigned, unsigned>> runs;
    std::vector<unsigned char> pass;
    std::vector<unsigned> hits, close;
    const NeighbourGrid::Stencil near = grid.stencil(h4);
    for (size_t c = 0; c < grid.buckets(); ++c) {
      if (grid.begin(c) == grid.end(c)) continue;
      runs.clear();
      grid.near_bucket(c, near, [&](unsigned s0, unsigned s1) {
        if (s1 > grid.begin(c)) runs.emplace_back(std::max(s0, grid.begin(c)), s1);
      });
      for (unsigned sa = grid.begin(c); sa < grid.end(c); ++sa) {
        const double xa = TX[sa], ya = TY[sa], za = TZ[sa], ua = vx[sa], va = vy[sa], wa = vz[sa];
        hits.clear();
        close.clear();
        for (const auto& [s0, s1] : runs) {
          const unsigned first = std::max(s0, sa + 1);
          if (first >= s1) continue;
          const size_t len = s1 - first;
          pass.resize(2 * len);
          for (size_t k = 0; k < len; ++k) {
            const size_t sb = first + k;
            const double dx = xa - TX[sb], dy = ya - TY[sb], dz = za - TZ[sb];
            const double d2 = dx * dx + dy * dy + dz * dz;
            const double apart = dx * (ua - vx[sb]) + dy * (va - vy[sb]) + dz * (wa - vz[sb]);  // symmetric in a, b
            pass[k] = (d2 <= d2_max) & (d2 >= d2_min) & (apart > 0);  // Eq. 5 (and Eq. 6 for close pairs), Eq. 7
            pass[len + k] = d2 < d2_close;
          }
          size_t nh = hits.size(), nc = close.size();
          hits.resize(nh + len);
          close.resize(nc + len);
          for (size_t k = 0; k < len; ++k) {
            hits[nh] = first + static_cast<unsigned>(k);
            nh += pass[k];
            close[nc] = first + static_cast<unsigned>(k);
            nc += pass[len + k];
          }
          hits.resize(nh);
          close.resize(nc);
        }
        for (const unsigned sb : hits) f(sa, sb, close);
      }
    }
  }

 private:
  /// The thin points: every owned one, and the halo ones within alpha4 d0 / 2
  /// of the owned region (`region`, grown by that): a pair whose midpoint
  /// this rank owns has both particles there.
  const std::vector<const Vec3*>& collect(const Points& pts, const Particles& own, const Particles& halo,
                                          Attribute thin, const std::vector<char>& dead, std::pair<Vec3, Vec3> r) {
    const auto& thin_own = own[thin];
    const auto& thin_halo = halo[thin];
    for (unsigned j = 0; j < pts.size(); ++j) {
      if (dead[j] || (j < own.size() ? thin_own[j] : thin_halo[j - own.size()]) == 0) continue;
      const Vec3& x = pts.x(j);
      const auto& [lo, hi] = r;
      if (j >= own.size() && (x.x < lo.x || x.y < lo.y || x.z < lo.z || x.x > hi.x || x.y > hi.y || x.z > hi.z))
        continue;
      index.push_back(j);
      pos.push_back(&x);
    }
    return pos;
  }
};
}  // namespace

std::vector<SheetStage::Candidate> SheetStage::candidates(Particles& p, const Neighbours& nb,
                                                          const std::vector<char>& dead) {
  Phase ph(candidates_event_);
  const double h1 = prm_.alpha1 * d0_, h3 = prm_.alpha3 * d0_, h4 = prm_.alpha4 * d0_;
  // The halo again, for the thin flags just computed on the other ranks:
  // the owned particles have not moved, so it is the same set in the same
  // order, and nb's grid indexes it too. Masses are the ones after removal.
  const Particles halo = dec_.gather_halo_particles(p, h1);
  const Points pts(p, halo, density_mass_);
  if (pts.size() != nb.pts.size()) throw std::logic_error("sheet stage: halo changed between passes");
  auto region = dec_.owned_region(dec_.rank());
  for (int a = 0; a < 3; ++a) {
    region.first[a] -= 0.5 * h4;
    region.second[a] += 0.5 * h4;
  }
  const ThinPairs thin(pts, p, halo, thin_, dead, region, h4);
  const double *TX = thin.grid.coordinate(0), *TY = thin.grid.coordinate(1), *TZ = thin.grid.coordinate(2);
  // Eq. 11 at a candidate, summed in fixed point (multiples of 2^-32 m0):
  // integer sums do not depend on the order of the terms, so the density,
  // which orders the greedy selection (Eq. 8), has the same bits on every
  // decomposition. Resolution 2^-32 m0 per term, far below any density
  // difference that matters; no overflow below 2^31 m0.
  const double unit = m0_ * 0x1p-32, inv_unit = 1 / unit;
  std::vector<char> mine;
  thin.for_each_pair(h3, h4, [&](unsigned sa, unsigned sb, const std::vector<unsigned>& close) {
    // The owner of the midpoint handles the pair, then Eq. 6 (no particle
    // near the midpoint), then the solids. The pair is oriented by id (i the
    // smaller).
    const bool a_first = thin.id[sa] < thin.id[sb];
    const unsigned si = a_first ? sa : sb, sj = a_first ? sb : sa;
    const Vec3 xi = thin.grid.sorted(si), xj = thin.grid.sorted(sj);
    const Vec3 m = 0.5 * (xi + xj);
    if (!dec_.owns(m)) return;
    // In a sheet the particle that fills a midpoint is mostly thin too:
    // first the close thin partners of sa (at hand), then all thin points,
    // then all points.
    for (const unsigned t : close) {
      const double ex = TX[t] - m.x, ey = TY[t] - m.y, ez = TZ[t] - m.z;
      if (ex * ex + ey * ey + ez * ez < h3 * h3) return;
    }
    if (thin.grid.any_closer(m, h3, [](unsigned) { return true; })) return;
    if (nb.grid.any_closer(m, h3, [&](unsigned k) { return !dead[k]; })) return;
    if (solids_ && solids_->distance(m) <= 1e-3 * dx_) return;  // not into a solid or a wall
    const unsigned i = thin.index[thin.grid.index(si)], j = thin.index[thin.grid.index(sj)];
    Candidate cand{m, xi, xj, pts.v(i), pts.v(j), 0, pts.m(i), pts.m(j), thin.id[si], thin.id[sj]};
    long long rho = 0;
    nb.grid.query(m, h1, [&](unsigned k, double e2) {
      // NOLINTNEXTLINE(bugprone-incorrect-roundings): terms >= 0, so + 1/2 and truncation round to nearest
      if (!dead[k]) rho += static_cast<long long>(pts.dm(k) * w_smooth(e2, h1) * inv_unit + 0.5);
    });
    cand.rho = static_cast<double>(rho) * unit;
    append(mine, cand);
  });
  return unpack<Candidate>(dec_.allgather(mine));
}

void SheetStage::compact_removed(Particles& p, const std::vector<char>& dead) {
  // The removed particles go now that no query needs the old indices; the
  // density of the survivors stays aligned with them.
  const auto owned_end = dead.begin() + static_cast<std::ptrdiff_t>(p.size());
  if (std::find(dead.begin(), owned_end, 1) == owned_end) return;
  std::vector<char> keep(p.size());
  for (size_t i = 0; i < p.size(); ++i) keep[i] = !dead[i];
  p.compact(keep);
  size_t w = 0;
  for (size_t r = 0; r < keep.size(); ++r)
    if (keep[r]) density_[w++] = density_[r];
  density_.resize(w);
}

std::vector<size_t> SheetStage::select(const std::vector<Candidate>& all, long long count, SheetReport& rep) const {
  // Eq. 8: start from the lowest density; Eq. 9: continue with the nearest
  // candidate beyond alpha3 d0 (within alpha4 d0), dropping those within
  // alpha3 d0 of each chosen one; restart from the lowest left.
  const double h3 = prm_.alpha3 * d0_, h4 = prm_.alpha4 * d0_;
  std::vector<const Vec3*> cpos;
  cpos.reserve(all.size());
  for (const auto& c : all) cpos.push_back(&c.m);
  NeighbourGrid cgrid(cpos, h4);
  std::vector<char> alive(all.size(), 1);
  std::vector<size_t> chosen;
  size_t lowest = 0;
  while (true) {
    while (lowest < all.size() && !alive[lowest]) ++lowest;
    if (lowest >= all.size()) break;
    size_t cur = lowest;
    for (;;) {
      if (prm_.max_particles > 0 && count + static_cast<long long>(chosen.size()) + 1 > prm_.max_particles) {
        rep.budget_reached = true;
        break;
      }
      chosen.push_back(cur);
      alive[cur] = 0;
      cgrid.query(all[cur].m, h3, [&](unsigned k, double) { alive[k] = 0; });
      size_t next = all.size();
      double best = 1e300;
      cgrid.query(all[cur].m, h4, [&](unsigned k, double d2) {
        if (alive[k] && (d2 < best || (d2 == best && k < next))) {
          best = d2;
          next = k;
        }
      });
      if (next == all.size()) break;
      cur = next;
    }
    if (rep.budget_reached) break;
  }
  return chosen;
}

void SheetStage::insert(Particles& p, const std::vector<Candidate>& all, const std::vector<size_t>& chosen) {
  // Mass, mode split: sequentially over the chosen list, identical on every rank.
  std::unordered_map<std::int64_t, double> M;
  for (size_t k : chosen) {
    M.emplace(all[k].ia, all[k].ma);
    M.emplace(all[k].ib, all[k].mb);
  }
  std::unordered_map<std::int64_t, size_t> local;  // only the sources
  {
    std::vector<std::int64_t> src;
    src.reserve(M.size());
    for (const auto& kv : M) src.push_back(kv.first);
    const IdSet w(src.begin(), src.end());
    for (size_t i = 0; i < p.size(); ++i)
      if (w.contains(p.id[i])) local.emplace(p.id[i], i);
  }
  for (size_t n = 0; n < chosen.size(); ++n) {
    const Candidate& c = all[chosen[n]];
    const double ma = M[c.ia], mb = M[c.ib];
    const double m_new = (ma + mb) / 3;
    M[c.ia] = ma * 2 / 3;
    M[c.ib] = mb * 2 / 3;
    const std::int64_t nid = next_id_ + static_cast<std::int64_t>(n);
    last_.push_back({nid, c.ia, c.ib, c.m, c.pa, c.pb, c.ua, c.ub, c.rho});
    if (!dec_.owns(c.m)) continue;
    p.push_back(c.m, 0.5 * (c.ua + c.ub), m_new, nid);
    const size_t i = p.size() - 1;
    p[inserted_][i] = 1;
    p[thin_][i] = 1;
    p[src_a_][i] = static_cast<double>(c.ia);
    p[src_b_][i] = static_cast<double>(c.ib);
    p[share_][i] = ma / (ma + mb);
  }
  for (const auto& [sid, m] : M)
    if (auto it = local.find(sid); it != local.end()) p.mass[it->second] = m;
  next_id_ += static_cast<std::int64_t>(chosen.size());
}

SheetReport SheetStage::pass(Particles& p, bool exact_ratio, std::shared_ptr<const NeighbourGrid>* keep) {
  SheetReport rep;
  std::vector<char> dead;
  Particles halo;
  std::unique_ptr<Neighbours> nb;
  {
    Phase ph(covariance_event_);
    halo = dec_.gather_halo_particles(p, prm_.alpha1 * d0_);
    nb = std::make_unique<Neighbours>(p, halo, density_mass_, prm_.alpha1 * d0_);
    anisotropy(p, *nb, exact_ratio);
  }
  {
    Phase ph(removal_event_);
    // The halo carries the neighbours' attributes of the last step (inserted).
    rep.removed = remove(p, *nb, dead);
  }
  // The survivors keep the flags computed with the removed particles still
  // present: the removed ones were redundant (Eq. 13-14) by definition.
  std::vector<Candidate> all = candidates(p, *nb, dead);
  compact_removed(p, dead);
  last_.clear();
  // A pass that removed and inserted nothing leaves the particles as the
  // grid indexes them (same set, order and positions): the grid is kept.
  auto done = [&]() {
    if (keep && rep.inserted == 0 && rep.removed == 0)
      *keep = std::make_shared<const NeighbourGrid>(std::move(nb->grid));
    return rep;
  };
  if (all.empty()) return done();
  Phase ph(insertion_event_);
  // A deterministic order (Eq. 8 takes the lowest density first); identical
  // midpoints from different pairs are kept once.
  std::sort(all.begin(), all.end(), [](const Candidate& x, const Candidate& y) {
    return std::tie(x.rho, x.m.x, x.m.y, x.m.z, x.ia, x.ib) < std::tie(y.rho, y.m.x, y.m.y, y.m.z, y.ia, y.ib);
  });
  {
    std::set<std::tuple<double, double, double>> seen;
    std::vector<Candidate> unique;
    for (const auto& c : all)
      if (seen.insert({c.m.x, c.m.y, c.m.z}).second) unique.push_back(c);
    all.swap(unique);
  }
  const std::vector<size_t> chosen = select(all, dec_.sum(static_cast<long long>(p.size())), rep);
  insert(p, all, chosen);
  rep.inserted = static_cast<long long>(chosen.size());
  return done();
}

// --- the stage in the pipeline ---

std::string SheetStage::describe() const {
  char b[320];
  std::snprintf(b, sizeof b,
                "thin sheets (alpha1 %g, alpha2 %g, alpha3 %g, alpha4 %g, alpha6 %g, alpha7 %g, removal %s, "
                "budget %lld, mass %s)",
                prm_.alpha1, prm_.alpha2, prm_.alpha3, prm_.alpha4, prm_.alpha6, prm_.alpha7,
                prm_.removal_both ? "both" : "either", prm_.max_particles, density_mass_ ? "ghost" : "split");
  return b;
}

void SheetStage::connect(stage::FluidState& s) {
  // The ghost-mass stage's m_G weighs the density (Eq. 11) as it weighs
  // P2G.
  density_mass_ = s.transfer_mass;
  solids_ = &s.solids;
}

void SheetStage::run(stage::FluidState& s) {
  // Paper section 3, steps 1-4: thin particles, candidates, insertion, removal.
  // The grid is left for the ghost-mass stage, which runs next
  // (FluidState::shared_grid), when the pass changed no particle.
  const SheetReport r = pass(s.particles, s.output_follows, &s.shared_grid);
  s.shared_grid_reach = prm_.alpha1 * d0_;
  frame_inserted_ += r.inserted;
  frame_removed_ += r.removed;
  frame_budget_ = frame_budget_ || r.budget_reached;
}

void SheetStage::carry(stage::Carry& c, stage::FluidState&) {
  // next_id_ is not the largest id + 1 once the newest inserted particle has
  // been removed, so it is carried rather than recomputed.
  long long next = next_id_;
  c.count("next_id", next);
  next_id_ = next;
  c.count("frame_inserted", frame_inserted_);
  c.count("frame_removed", frame_removed_);
  c.flag("frame_budget", frame_budget_);
  c.flag("last_budget", last_budget_);
}

std::vector<stage::Column> SheetStage::columns() const {
  return {{"thin", "thin", "", 12},       {"inserted", "inserted", "", 12},
          {"removed", "removed", "", 12}, {"budget_reached"},
          {"inserted_mass_min"},          {"inserted_mass_mean"}};
}

std::vector<double> SheetStage::values(const stage::FluidState& s) {
  // Inserted particles: the mass P2G gives them (m_G with ghost_mass, else
  // the split mass), over all inserted particles alive at the frame.
  const Particles& p = s.particles;
  long long thin = 0, n_ins = 0;
  double ins_min = 1e300;
  core::CompensatedSum ins_sum;
  const auto& t = p[thin_];
  const auto& ins = p[inserted_];
  const auto& m = s.transfer_masses();
  for (size_t i = 0; i < p.size(); ++i) {
    thin += t[i] != 0;
    if (ins[i] == 0) continue;
    ++n_ins;
    ins_min = std::min(ins_min, m[i]);
    ins_sum.add(m[i]);
  }
  n_ins = dec_.sum(n_ins);
  const double ins_total = dec_.sum(ins_sum.value());
  ins_min = dec_.min(ins_min);
  std::vector<double> v = {
      static_cast<double>(dec_.sum(thin)), static_cast<double>(frame_inserted_),
      static_cast<double>(frame_removed_), frame_budget_ ? 1.0 : 0.0,
      n_ins > 0 ? ins_min : 0.0,           n_ins > 0 ? ins_total / static_cast<double>(n_ins) : 0.0};
  last_budget_ = frame_budget_;
  frame_inserted_ = frame_removed_ = 0;
  frame_budget_ = false;
  return v;
}

std::string SheetStage::note() const {
  return last_budget_ ? "particle budget sheets.max_particles reached: insertion limited" : "";
}

}  // namespace ghostflip::sheets
