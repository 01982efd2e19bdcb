#include "src/sheets/sheets.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cstring>
#include <numeric>
#include <set>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "src/core/events.hpp"
#include "src/particles/neighbour_grid.hpp"

namespace ghostflip {
namespace {

/// The owned particles followed by their halo copies, under one index j.
/// A halo carries the owner's attributes in the same slots
/// (Decomposition::gather_halo_particles adds them in order), so a slot of
/// the owned particles reads the halo copies too.
struct Points {
  const Particles& own;
  const Particles& halo;
  std::vector<const Vec3*> pos;
  Points(const Particles& o, const Particles& h) : own(o), halo(h) {
    pos.reserve(o.size() + h.size());
    for (const Vec3& x : o.position) pos.push_back(&x);
    for (const Vec3& x : h.position) pos.push_back(&x);
  }
  size_t size() const { return pos.size(); }
  const Vec3& x(size_t j) const { return *pos[j]; }
  const Vec3& v(size_t j) const { return j < own.size() ? own.velocity[j] : halo.velocity[j - own.size()]; }
  double m(size_t j) const { return j < own.size() ? own.mass[j] : halo.mass[j - own.size()]; }
  std::int64_t id(size_t j) const { return j < own.size() ? own.id[j] : halo.id[j - own.size()]; }
  double attr(size_t slot, size_t j) const {
    return j < own.size() ? own.attribute(slot)[j] : halo.attribute(slot)[j - own.size()];
  }
};

/// A candidate midpoint (Eq. 5-7) with what the selection and insertion need.
struct Candidate {
  Vec3 m, pa, pb, ua, ub;
  double rho = 0, ma = 0, mb = 0;
  std::int64_t ia = 0, ib = 0;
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

}  // namespace

SheetStage::SheetStage(const Scene& scene, const Decomposition& dec, Particles& p)
    : scene_(scene), dec_(dec), prm_(scene.sheets), d0_(scene.d0()) {
  a_thin_ = p.add_attribute("thin");
  a_ratio_ = p.add_attribute("sigma_ratio");
  a_inserted_ = p.add_attribute("inserted");
  a_src_a_ = p.add_attribute("source_a");
  a_src_b_ = p.add_attribute("source_b");
  a_share_ = p.add_attribute("share_a");
  std::fill(p.attribute(a_src_a_).begin(), p.attribute(a_src_a_).end(), -1.0);
  std::fill(p.attribute(a_src_b_).begin(), p.attribute(a_src_b_).end(), -1.0);
  // rho0: Eq. 11 at a particle of the seeded lattice (spacing d0, mass m0).
  const double h = prm_.alpha1 * d0_, m0 = scene.density * d0_ * d0_ * d0_;
  const int R = static_cast<int>(std::ceil(prm_.alpha1));
  for (int c = -R; c <= R; ++c)
    for (int b = -R; b <= R; ++b)
      for (int a = -R; a <= R; ++a) rho0_ += m0 * w_smooth(d0_ * d0_ * (a * a + b * b + c * c), h);
  long long maxid = -1;
  for (auto id : p.id) maxid = std::max<long long>(maxid, id);
  next_id_ = dec.max(maxid) + 1;
}

void SheetStage::anisotropy(Particles& p, const Particles& halo) {
  // Eq. 1-4: weighted mean and covariance of the neighbours under W_smooth of
  // radius alpha1 d0, then its eigenvalues sigma1 >= sigma2 >= sigma3; the
  // covariance is taken about the weighted mean (Eq. 2). Eq. 11: density.
  const double h = prm_.alpha1 * d0_;
  const Points pts(p, halo);
  NeighbourGrid grid(pts.pos, 0.5 * h);  // half-radius buckets: fewer points tested per query
  density_.assign(p.size(), 0.0);
  auto& thin = p.attribute(a_thin_);
  auto& ratio = p.attribute(a_ratio_);
  const auto& inserted = p.attribute(a_inserted_);
  // Interior shortcut: a particle whose kernel ball lies in cells that all
  // hold particles is inside the bulk, where the neighbourhood is full and
  // isotropic: not thin (ratio 1). Its density is only needed for removal
  // (Eq. 13), so it is computed for inserted particles only. This skips the
  // O(alpha1^3) neighbour sum for the bulk, which is most of the liquid.
  const double dx = scene_.grid.dx;
  const int R = static_cast<int>(std::ceil(h / dx));
  Box3i box;
  {
    const Box3i own = dec_.owned(Stagger::Cell);
    box = own;
    for (int a = 0; a < 3; ++a) { box.lo[a] -= R + 1; box.hi[a] += R + 1; }
  }
  const long long bx = box.extent(0), bxy = bx * box.extent(1);
  std::vector<unsigned char> occupied(static_cast<size_t>(box.volume()), 0);
  auto cell_index = [&](const Vec3& x, int di, int dj, int dk) -> long long {
    const int c[3] = {static_cast<int>(std::floor(x.x / dx)) + di, static_cast<int>(std::floor(x.y / dx)) + dj,
                      static_cast<int>(std::floor(x.z / dx)) + dk};
    for (int a = 0; a < 3; ++a)
      if (c[a] < box.lo[a] || c[a] >= box.hi[a]) return -1;
    return (c[0] - box.lo[0]) + bx * (c[1] - box.lo[1]) + bxy * (c[2] - box.lo[2]);
  };
  for (const Vec3* x : pts.pos)
    if (const long long c = cell_index(*x, 0, 0, 0); c >= 0) occupied[c] = 1;
  auto interior = [&](const Vec3& x) {
    for (int dk = -R; dk <= R; ++dk)
      for (int dj = -R; dj <= R; ++dj)
        for (int di = -R; di <= R; ++di) {
          const long long c = cell_index(x, di, dj, dk);
          if (c < 0 || !occupied[c]) return false;
        }
    return true;
  };
  for (size_t i = 0; i < p.size(); ++i) {
    const Vec3 xi = p.position[i];
    if (inserted[i] == 0 && interior(xi)) {
      ratio[i] = 1.0;
      thin[i] = 0.0;
      density_[i] = rho0_;
      continue;
    }
    double ws = 0, rho = 0;
    double m1[3] = {0, 0, 0}, m2[6] = {0, 0, 0, 0, 0, 0};  // first moments; xx yy zz xy xz yz
    const double inv_h2 = 1.0 / (h * h);
    grid.query(xi, h, [&](unsigned j, double d2) {
      const double w = 1.0 - d2 * inv_h2;  // W_smooth (Eq. 3); the query returns |r| <= h only
      rho += pts.m(j) * w;
      const Vec3 d = pts.x(j) - xi;
      ws += w;
      m1[0] += w * d.x; m1[1] += w * d.y; m1[2] += w * d.z;
      m2[0] += w * d.x * d.x; m2[1] += w * d.y * d.y; m2[2] += w * d.z * d.z;
      m2[3] += w * d.x * d.y; m2[4] += w * d.x * d.z; m2[5] += w * d.y * d.z;
    });
    density_[i] = rho;
    double r = 1.0;
    if (ws > 0) {
      const Eigen::Vector3d mean(m1[0] / ws, m1[1] / ws, m1[2] / ws);
      Eigen::Matrix3d C;
      C << m2[0], m2[3], m2[4], m2[3], m2[1], m2[5], m2[4], m2[5], m2[2];
      C = C / ws - mean * mean.transpose();
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C, Eigen::EigenvaluesOnly);
      const double s_max = es.eigenvalues()(2), s_min = std::max(0.0, es.eigenvalues()(0));
      r = s_max > 0 ? s_min / s_max : 1.0;  // a lone particle is not a sheet
    }
    ratio[i] = r;
    thin[i] = r <= prm_.alpha2 ? 1.0 : 0.0;
  }
}

long long SheetStage::remove(Particles& p, const Particles& halo) {
  // Eq. 13: rho > alpha6 rho0 and no longer thin; Eq. 14: closer than
  // alpha7 d0 to another particle (of two close inserted particles only the
  // newer one goes, so one stays).
  const auto& inserted = p.attribute(a_inserted_);
  const bool any_inserted = std::any_of(inserted.begin(), inserted.end(), [](double v) { return v != 0; });
  const Points pts(p, halo);
  NeighbourGrid grid(any_inserted ? pts.pos : std::vector<const Vec3*>{}, d0_);
  const double h7 = prm_.alpha7 * d0_;
  struct Removal { std::int64_t id, a, b; double m, share; };
  std::vector<char> mine;
  for (size_t i = 0; i < p.size(); ++i) {
    if (inserted[i] == 0) continue;
    const bool eq13 = density_[i] > prm_.alpha6 * rho0_ && p.attribute(a_ratio_)[i] >= prm_.alpha2;
    bool eq14 = false;
    grid.query(p.position[i], h7, [&](unsigned j, double d2) {
      if (j == i || d2 >= h7 * h7) return;  // Eq. 14 is strict
      if (pts.attr(a_inserted_, j) == 0 || pts.id(j) < p.id[i]) eq14 = true;
    });
    if (prm_.removal_both ? (eq13 && eq14) : (eq13 || eq14))
      append(mine, Removal{p.id[i], static_cast<std::int64_t>(p.attribute(a_src_a_)[i]),
                           static_cast<std::int64_t>(p.attribute(a_src_b_)[i]), p.mass[i], p.attribute(a_share_)[i]});
  }
  auto all = unpack<Removal>(dec_.allgather(mine));
  if (all.empty()) return 0;
  std::sort(all.begin(), all.end(), [](const Removal& x, const Removal& y) { return x.id < y.id; });
  // Which sources still exist (anywhere) and are not being removed now.
  std::unordered_map<std::int64_t, size_t> local;
  for (size_t i = 0; i < p.size(); ++i) local.emplace(p.id[i], i);
  std::unordered_set<std::int64_t> removing;
  for (const auto& r : all) removing.insert(r.id);
  std::vector<long long> found(2 * all.size(), 0);
  for (size_t k = 0; k < all.size(); ++k) {
    found[2 * k] = all[k].a >= 0 && local.count(all[k].a) && !removing.count(all[k].a);
    found[2 * k + 1] = all[k].b >= 0 && local.count(all[k].b) && !removing.count(all[k].b);
  }
  dec_.sum(found.data(), static_cast<int>(found.size()));
  std::vector<char> keep(p.size(), 1);
  long long removed = 0;
  for (size_t k = 0; k < all.size(); ++k) {
    const auto& r = all[k];
    const bool a_ok = found[2 * k] > 0, b_ok = found[2 * k + 1] > 0;
    if (!a_ok && !b_ok) continue;  // nowhere to return the mass: keep the particle
    const double to_a = a_ok && b_ok ? r.m * r.share : (a_ok ? r.m : 0.0);
    const double to_b = a_ok && b_ok ? r.m - to_a : (b_ok ? r.m : 0.0);
    if (a_ok && local.count(r.a)) p.mass[local[r.a]] += to_a;
    if (b_ok && local.count(r.b)) p.mass[local[r.b]] += to_b;
    if (local.count(r.id)) keep[local[r.id]] = 0;
    ++removed;
  }
  p.compact(keep);
  size_t w = 0;  // the density of the survivors stays aligned with them
  for (size_t r = 0; r < keep.size(); ++r)
    if (keep[r]) density_[w++] = density_[r];
  density_.resize(w);
  return removed;
}

long long SheetStage::insert(Particles& p, SheetReport& rep) {
  const Events& ev = Events::get();
  const double h1 = prm_.alpha1 * d0_, h3 = prm_.alpha3 * d0_, h4 = prm_.alpha4 * d0_;
  std::vector<Candidate> all;
  {
    Phase ph(ev.sheet_candidates);
    const Particles halo = dec_.gather_halo_particles(p, h1);
    const Points pts(p, halo);
    std::vector<std::int64_t> ids(pts.size());
    for (size_t j = 0; j < pts.size(); ++j) ids[j] = pts.id(j);
    // Keys = ids: neighbours come in an order independent of the ranks, so the
    // candidate density below is the same sum on any decomposition.
    NeighbourGrid grid(pts.pos, 0.5 * h4, &ids);
    auto thin = [&](unsigned j) { return pts.attr(a_thin_, j) != 0; };
    std::vector<char> mine;
    // A pair whose midpoint this rank owns has both particles within
    // alpha4 d0 / 2 of the owned region: other halo particles cannot start one.
    auto [rlo, rhi] = dec_.owned_region(dec_.rank());
    for (int a = 0; a < 3; ++a) { rlo[a] -= 0.5 * h4; rhi[a] += 0.5 * h4; }
    for (unsigned i = 0; i < pts.size(); ++i) {
      if (!thin(i)) continue;
      const Vec3& xi = pts.x(i);
      if (i >= p.size() && (xi.x < rlo.x || xi.y < rlo.y || xi.z < rlo.z || xi.x > rhi.x || xi.y > rhi.y || xi.z > rhi.z))
        continue;
      grid.query(xi, h4, [&](unsigned j, double d2) {
        if (!thin(j) || ids[j] <= ids[i] || d2 < h3 * h3) return;  // Eq. 5, each pair once
        if (dot(pts.x(i) - pts.x(j), pts.v(i) - pts.v(j)) <= 0) return;  // Eq. 7: moving apart
        const Vec3 m = 0.5 * (pts.x(i) + pts.x(j));
        if (dec_.owner_of_cell(dec_.cell_of(m)) != dec_.rank()) return;  // the midpoint's owner handles it
        if (valid_position_ && !valid_position_(m)) return;
        bool empty = true;                                                 // Eq. 6
        grid.query(m, h3, [&](unsigned, double e2) { empty = empty && e2 >= h3 * h3; });
        if (!empty) return;
        Candidate c{m, pts.x(i), pts.x(j), pts.v(i), pts.v(j), 0, pts.m(i), pts.m(j), ids[i], ids[j]};
        // Eq. 11 at the midpoint (the grid's visiting order is rank independent).
        grid.query(m, h1, [&](unsigned k, double e2) { c.rho += pts.m(k) * w_smooth(e2, h1); });
        append(mine, c);
      });
    }
    all = unpack<Candidate>(dec_.allgather(mine));
  }
  last_.clear();
  if (all.empty()) return 0;

  Phase ph(ev.sheet_insertion);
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
  std::vector<const Vec3*> cpos;
  for (const auto& c : all) cpos.push_back(&c.m);
  NeighbourGrid cgrid(cpos, h4);
  std::vector<char> alive(all.size(), 1);
  std::vector<size_t> chosen;
  const long long count = dec_.sum(static_cast<long long>(p.size()));
  size_t lowest = 0;
  while (true) {
    while (lowest < all.size() && !alive[lowest]) ++lowest;
    if (lowest >= all.size()) break;
    size_t cur = lowest;  // Eq. 8: restart from the lowest density
    for (;;) {
      if (prm_.max_particles > 0 && count + static_cast<long long>(chosen.size()) + 1 > prm_.max_particles) {
        rep.budget_reached = true;
        break;
      }
      chosen.push_back(cur);
      alive[cur] = 0;
      cgrid.query(all[cur].m, h3, [&](unsigned k, double) { alive[k] = 0; });  // drop those within alpha3 d0
      // Eq. 9: continue with the nearest candidate beyond alpha3 d0 (within alpha4 d0).
      size_t next = all.size();
      double best = 1e300;
      cgrid.query(all[cur].m, h4, [&](unsigned k, double d2) {
        if (alive[k] && (d2 < best || (d2 == best && k < next))) { best = d2; next = k; }
      });
      if (next == all.size()) break;
      cur = next;
    }
    if (rep.budget_reached) break;
  }
  // Mass, mode split: sequentially over the chosen list, identical on every rank.
  std::unordered_map<std::int64_t, double> M;
  for (size_t k : chosen) {
    M.emplace(all[k].ia, all[k].ma);
    M.emplace(all[k].ib, all[k].mb);
  }
  std::unordered_map<std::int64_t, size_t> local;
  for (size_t i = 0; i < p.size(); ++i) local.emplace(p.id[i], i);
  for (size_t n = 0; n < chosen.size(); ++n) {
    const Candidate& c = all[chosen[n]];
    const double ma = M[c.ia], mb = M[c.ib];
    const double m_new = (ma + mb) / 3;
    M[c.ia] = ma * 2 / 3;
    M[c.ib] = mb * 2 / 3;
    const std::int64_t nid = next_id_ + static_cast<std::int64_t>(n);
    last_.push_back({nid, c.ia, c.ib, c.m, c.pa, c.pb, c.ua, c.ub, c.rho});
    if (dec_.owner_of_cell(dec_.cell_of(c.m)) != dec_.rank()) continue;
    p.push_back(c.m, 0.5 * (c.ua + c.ub), m_new, nid);
    const size_t i = p.size() - 1;
    p.attribute(a_inserted_)[i] = 1;
    p.attribute(a_thin_)[i] = 1;
    p.attribute(a_src_a_)[i] = static_cast<double>(c.ia);
    p.attribute(a_src_b_)[i] = static_cast<double>(c.ib);
    p.attribute(a_share_)[i] = ma / (ma + mb);
  }
  for (const auto& [sid, m] : M)
    if (auto it = local.find(sid); it != local.end()) p.mass[it->second] = m;
  next_id_ += static_cast<std::int64_t>(chosen.size());
  return static_cast<long long>(chosen.size());
}

SheetReport SheetStage::run(Particles& p) {
  const Events& ev = Events::get();
  SheetReport rep;
  {
    Phase ph(ev.sheet_covariance);
    const Particles halo = dec_.gather_halo_particles(p, prm_.alpha1 * d0_);
    anisotropy(p, halo);
    Phase ph2(ev.sheet_removal);
    // The halo carries the neighbours' attributes of the last step (inserted).
    rep.removed = remove(p, halo);
  }
  // The survivors keep the flags computed with the removed particles still
  // present: the removed ones were redundant (Eq. 13-14) by definition.
  rep.inserted = insert(p, rep);
  return rep;
}

}  // namespace ghostflip
