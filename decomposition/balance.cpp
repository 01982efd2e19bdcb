#include "decomposition/balance.hpp"

#include <petscsys.h>

#include <algorithm>
#include <cmath>

#include "src/core/error.hpp"
#include "src/core/petsc.hpp"

namespace ghostflip::decomposition {

BalanceOptions BalanceOptions::from_options() {
  BalanceOptions o;
  o.enabled = core::option_bool(nullptr, "-balance", o.enabled);
  PetscBool set = PETSC_FALSE;
  PetscReal v = 0;
  GF_PETSC(PetscOptionsGetReal(nullptr, nullptr, "-balance_threshold", &v, &set));
  if (set) {
    if (!(v >= 1)) throw core::InputError("option -balance_threshold: " + std::to_string(v) + ", expected >= 1");
    o.threshold = v;
  }
  GF_PETSC(PetscOptionsGetReal(nullptr, nullptr, "-balance_cell_weight", &v, &set));
  if (set) {
    if (!(v >= 0)) throw core::InputError("option -balance_cell_weight: " + std::to_string(v) + ", expected >= 0");
    o.cell_weight = v;
  }
  GF_PETSC(PetscOptionsGetReal(nullptr, nullptr, "-balance_box_weight", &v, &set));
  if (set) {
    if (!(v >= 0)) throw core::InputError("option -balance_box_weight: " + std::to_string(v) + ", expected >= 0");
    o.box_weight = v;
  }
  return o;
}

Load load_of(const Particles& p, const Field& phi) {
  Load l;
  l.particles = static_cast<long long>(p.size());
  grid::for_each(phi.owned(), [&](int i, int j, int k) { l.liquid_cells += phi(i, j, k) < 0; });
  return l;
}

Imbalance imbalance(const Decomposition& dec, const Load& mine) {
  long long sums[2] = {mine.particles, mine.liquid_cells};
  const long long maxp = dec.max(mine.particles), maxc = dec.max(mine.liquid_cells);
  dec.sum(sums, 2);
  Imbalance r;
  if (sums[0] > 0) r.particles = static_cast<double>(maxp) * dec.size() / static_cast<double>(sums[0]);
  if (sums[1] > 0) r.liquid_cells = static_cast<double>(maxc) * dec.size() / static_cast<double>(sums[1]);
  return r;
}

std::string Split::describe() const {
  std::string s;
  for (int a = 0; a < 3; ++a) {
    if (a) s += "x";
    s += std::to_string(ranges[a].size());
  }
  s += " (";
  for (int a = 0; a < 3; ++a) {
    if (a) s += ", ";
    s += "xyz"[a];
    s += " ";
    for (size_t r = 0; r < ranges[a].size(); ++r) {
      if (r) s += "+";
      s += std::to_string(ranges[a][r]);
    }
  }
  return s + ")";
}

int balance_block(const GridGeometry& g) {
  Index3 n = g.cells;
  int block = 1;
  while (static_cast<double>(n[0]) * n[1] * n[2] > 32768.0 && n[0] % 2 == 0 && n[1] % 2 == 0 && n[2] % 2 == 0) {
    for (int& e : n) e /= 2;
    block *= 2;
  }
  return block;
}

namespace {

/// Inclusive prefix sums over the blocks, for box sums in O(1).
class Prefix {
 public:
  Prefix(const std::vector<double>& v, const Index3& b) : b_(b), s_(size_t(b[0] + 1) * (b[1] + 1) * (b[2] + 1), 0.0) {
    for (int k = 0; k < b[2]; ++k)
      for (int j = 0; j < b[1]; ++j)
        for (int i = 0; i < b[0]; ++i)
          at(i + 1, j + 1, k + 1) = v[size_t(i) + size_t(b[0]) * (size_t(j) + size_t(b[1]) * k)] + at(i, j + 1, k + 1) +
                                    at(i + 1, j, k + 1) + at(i + 1, j + 1, k) - at(i, j, k + 1) - at(i, j + 1, k) -
                                    at(i + 1, j, k) + at(i, j, k);
  }
  double sum(const Index3& lo, const Index3& hi) const {
    return get(hi[0], hi[1], hi[2]) - get(lo[0], hi[1], hi[2]) - get(hi[0], lo[1], hi[2]) - get(hi[0], hi[1], lo[2]) +
           get(lo[0], lo[1], hi[2]) + get(lo[0], hi[1], lo[2]) + get(hi[0], lo[1], lo[2]) - get(lo[0], lo[1], lo[2]);
  }

 private:
  double& at(int i, int j, int k) { return s_[size_t(i) + size_t(b_[0] + 1) * (size_t(j) + size_t(b_[1] + 1) * k)]; }
  double get(int i, int j, int k) const {
    return s_[size_t(i) + size_t(b_[0] + 1) * (size_t(j) + size_t(b_[1] + 1) * k)];
  }
  Index3 b_;
  std::vector<double> s_;
};

using Cuts = std::array<std::vector<int>, 3>;  // per axis, slab boundaries in blocks (0 .. B)

struct Score {
  double max = 0, squares = 0;
  bool operator<(const Score& o) const { return max < o.max || (max == o.max && squares < o.squares); }
};

Score score(const Prefix& cost, const Cuts& c) {
  Score s;
  for (size_t k = 0; k + 1 < c[2].size(); ++k)
    for (size_t j = 0; j + 1 < c[1].size(); ++j)
      for (size_t i = 0; i + 1 < c[0].size(); ++i) {
        const double w = cost.sum({c[0][i], c[1][j], c[2][k]}, {c[0][i + 1], c[1][j + 1], c[2][k + 1]});
        s.max = std::max(s.max, w);
        s.squares += w * w;
      }
  return s;
}

}  // namespace

Split balanced_split(const Decomposition& dec, const Particles& p, const Field& phi, const BalanceOptions& o) {
  const GridGeometry& g = dec.geometry();
  const Index3& n = g.cells;
  const int block = balance_block(g);
  Index3 B;
  for (int a = 0; a < 3; ++a) B[a] = (n[a] + block - 1) / block;
  const size_t blocks = size_t(B[0]) * B[1] * B[2];
  auto index = [&](int i, int j, int k) {
    return size_t(i / block) + size_t(B[0]) * (size_t(j / block) + size_t(B[1]) * (k / block));
  };
  // Counts, so that the sum is exact and every rank decides on the same bits.
  std::vector<long long> counts(2 * blocks, 0);
  for (const Vec3& x : p.position) {
    const Index3 c = dec.cell_of(x);
    ++counts[index(c[0], c[1], c[2])];
  }
  grid::for_each(phi.owned(), [&](int i, int j, int k) {
    if (phi(i, j, k) < 0) ++counts[blocks + index(i, j, k)];
  });
  dec.sum(counts.data(), static_cast<int>(counts.size()));
  std::vector<double> cost(blocks), parts(blocks), liquid(blocks);
  for (int k = 0; k < B[2]; ++k)
    for (int j = 0; j < B[1]; ++j)
      for (int i = 0; i < B[0]; ++i) {
        const size_t b = size_t(i) + size_t(B[0]) * (size_t(j) + size_t(B[1]) * k);
        const double box = double(std::min(block, n[0] - i * block)) * std::min(block, n[1] - j * block) *
                           std::min(block, n[2] - k * block);
        parts[b] = static_cast<double>(counts[b]);
        liquid[b] = static_cast<double>(counts[blocks + b]);
        cost[b] = parts[b] + o.cell_weight * liquid[b] + o.box_weight * box;
      }
  const Prefix pc(cost, B);
  const int halo = dec.halo();
  // Slab widths in cells (the last block along an axis may be partial).
  auto width = [&](int a, const std::vector<int>& c, size_t r) {
    return std::min(c[r + 1] * block, n[a]) - c[r] * block;
  };
  auto valid = [&](int a, const std::vector<int>& c) {
    for (size_t r = 0; r + 1 < c.size(); ++r) {
      const int w = width(a, c, r);
      if (w < 1 || (c.size() > 2 && w < halo)) return false;
    }
    return true;
  };
  const int ranks = dec.size();
  bool found = false;
  Cuts best;
  Score best_score;
  double best_area = 0;
  for (int p0 = 1; p0 <= ranks; ++p0) {
    if (ranks % p0) continue;
    for (int p1 = 1; p1 <= ranks / p0; ++p1) {
      if ((ranks / p0) % p1) continue;
      const Index3 P{p0, p1, ranks / p0 / p1};
      // First boundaries: equal shares of each axis's marginal work.
      Cuts c;
      bool ok = true;
      for (int a = 0; a < 3 && ok; ++a) {
        std::vector<double> marginal(size_t(B[a]), 0.0);
        for (int t = 0; t < B[a]; ++t) {
          Index3 lo{0, 0, 0}, hi = B;
          lo[a] = t;
          hi[a] = t + 1;
          marginal[size_t(t)] = pc.sum(lo, hi);
        }
        double total = 0;
        for (double m : marginal) total += m;
        c[a].assign(size_t(P[a]) + 1, 0);
        c[a].back() = B[a];
        double acc = 0;
        int t = 0;
        for (int r = 1; r < P[a]; ++r) {
          const double target = total * r / P[a];
          while (t < B[a] && acc + marginal[size_t(t)] <= target) acc += marginal[size_t(t++)];
          // The nearer of the two boundaries around the target.
          int cut = t;
          if (t < B[a] && target - acc > acc + marginal[size_t(t)] - target) cut = t + 1;
          c[a][size_t(r)] = cut;
        }
        // Thin slabs pushed apart: at least ceil(halo / block) blocks each.
        const int m = P[a] > 1 ? (halo + block - 1) / block : 1;
        for (int r = 1; r < P[a]; ++r) c[a][size_t(r)] = std::max(c[a][size_t(r)], c[a][size_t(r - 1)] + m);
        for (int r = P[a] - 1; r >= 1; --r) c[a][size_t(r)] = std::min(c[a][size_t(r)], c[a][size_t(r + 1)] - m);
        ok = c[a][1] >= m && valid(a, c[a]);
      }
      if (!ok) continue;
      // Then each boundary moved a block at a time while the largest
      // rank's work falls (ties: the sum of squares).
      Score s = score(pc, c);
      for (int pass = 0; pass < 1000; ++pass) {
        Score step = s;
        int ba = -1, br = 0, bd = 0;
        for (int a = 0; a < 3; ++a)
          for (int r = 1; r < P[a]; ++r)
            for (int d : {-1, 1}) {
              c[a][size_t(r)] += d;
              if (c[a][size_t(r)] > c[a][size_t(r - 1)] && c[a][size_t(r)] < c[a][size_t(r + 1)] && valid(a, c[a])) {
                const Score t = score(pc, c);
                if (t < step) {
                  step = t;
                  ba = a;
                  br = r;
                  bd = d;
                }
              }
              c[a][size_t(r)] -= d;
            }
        if (ba < 0) break;
        c[size_t(ba)][size_t(br)] += bd;
        s = step;
      }
      double area = 0;  // cut planes, in cell faces
      for (int a = 0; a < 3; ++a) area += double(P[a] - 1) * n[(a + 1) % 3] * n[(a + 2) % 3];
      const bool better =
          !found || s.max < best_score.max * (1 - 0.01) || (s.max <= best_score.max * (1 + 0.01) && area < best_area);
      if (better) {
        found = true;
        best = c;
        best_score = s;
        best_area = area;
      }
    }
  }
  Split out;
  if (!found) {  // no process grid allows slabs of `halo` cells: keep dec's split
    out.ranges = dec.ranges();
  } else {
    for (int a = 0; a < 3; ++a)
      for (size_t r = 0; r + 1 < best[a].size(); ++r) out.ranges[a].push_back(width(a, best[a], r));
  }
  // The prediction, from the same histogram, in cells.
  const Prefix pp(parts, B), pl(liquid, B);
  double tp = 0, tl = 0, mp = 0, ml = 0;
  Index3 lo{0, 0, 0};
  for (size_t k = 0; k < out.ranges[2].size(); ++k) {
    lo[1] = 0;
    for (size_t j = 0; j < out.ranges[1].size(); ++j) {
      lo[0] = 0;
      for (size_t i = 0; i < out.ranges[0].size(); ++i) {
        const Index3 hi{lo[0] + out.ranges[0][i], lo[1] + out.ranges[1][j], lo[2] + out.ranges[2][k]};
        // Boundaries on block edges but for dec's own split (found false),
        // whose prediction is then approximate.
        Index3 bl, bh;
        for (int a = 0; a < 3; ++a) {
          bl[a] = lo[a] / block;
          bh[a] = (hi[a] + block - 1) / block;
        }
        const double a = pp.sum(bl, bh), b = pl.sum(bl, bh);
        tp += a;
        tl += b;
        mp = std::max(mp, a);
        ml = std::max(ml, b);
        lo[0] = hi[0];
      }
      lo[1] += out.ranges[1][j];
    }
    lo[2] += out.ranges[2][k];
  }
  if (tp > 0) out.predicted.particles = mp * ranks / tp;
  if (tl > 0) out.predicted.liquid_cells = ml * ranks / tl;
  return out;
}

}  // namespace ghostflip::decomposition
