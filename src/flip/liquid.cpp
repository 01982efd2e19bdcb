#include "src/flip/liquid.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>
#include <vector>

namespace ghostflip::flip {

using core::Box3i;
using core::floor_int;
using core::Vec3;
using grid::for_each;
using grid::Stagger;

namespace {
/// Air pockets inside the liquid are liquid: a connected set of air cells
/// beside the liquid (distance under 1.5 dx) that no path of such cells
/// joins to air farther from it. As air such a pocket is a Dirichlet point
/// p = 0 inside the liquid, which neither the liquid (whose pressure there
/// is hydrostatic) nor enclosed air (which would hold the liquid's
/// pressure) has. At the floor of the dam break at 64^3 tunnels of one or
/// two cells along the depth open between particle columns from 0.2 s (3
/// pockets of 4-11 cells at 0.23 s, 54-55 of 1-25 at 0.3 s in two runs), each pulling
/// the liquid into it, and the pressure's iterations rose with them
/// (docs/performance.md, "Pressure preconditioners"). A pocket that holds a
/// cell a cell or more from the liquid (a bubble that the grid resolves)
/// stays air. Cells across a face closed by a solid (`weights`, may be
/// null) or a wall are not joined. The pockets are the fixed point of a
/// flood fill from the far air, each rank's over its ghosted box, the
/// ghosts exchanged until no rank finds more: the same on any rank count.
/// Halo filled (collective).
void close_pockets(const Decomposition& dec, const solids::FaceWeights* weights, Field& phi) {
  const double dx = dec.geometry().dx, far = 1.5 * dx;
  const core::Index3& cells = dec.geometry().cells;
  Box3i box = dec.ghosted(Stagger::Cell);
  for (int a = 0; a < 3; ++a) {
    box.lo[a] = std::max(box.lo[a], 0);
    box.hi[a] = std::min(box.hi[a], cells[a]);
  }
  const Box3i owned = dec.owned(Stagger::Cell);
  Field open = dec.make_field(Stagger::Cell, 0.0);  // 1: air joined to the far air (or far itself)
  std::vector<core::Index3> near;                   // the air beside the liquid, in the box
  // A cell whose faces a solid closes, all six, is no pocket: it has no
  // pressure and its liquid neighbours see the solid (a film on a solid's
  // face kept such cells inside the solid and was held back by them).
  // (The last ghost layer's high faces lie beyond the face fields: read as
  // closed, which leaves such a cell out of this rank's fill, and its owner
  // decides it.)
  auto sealed = [&](int i, int j, int k) {
    if (!weights) return false;
    for (int a = 0; a < 3; ++a) {
      core::Index3 hi{i, j, k};
      hi[a] += 1;
      if ((*weights)(a, i, j, k) > 0) return false;
      if (hi[a] < box.hi[a] && (*weights)(a, hi[0], hi[1], hi[2]) > 0) return false;
    }
    return true;
  };
  for_each(box, [&](int i, int j, int k) {
    const double p = phi(i, j, k);
    if (p >= far)
      open(i, j, k) = 1;
    else if (p >= 0 && !sealed(i, j, k))
      near.push_back({i, j, k});
  });
  auto joined = [&](const core::Index3& c, int a, int side, core::Index3& n) {
    n = c;
    n[a] += side;
    if (n[a] < box.lo[a] || n[a] >= box.hi[a]) return false;  // a wall, or beyond the ghosts
    if (!weights) return true;
    core::Index3 f = c;
    if (side > 0) f[a] += 1;
    return (*weights)(a, f[0], f[1], f[2]) > 0;
  };
  std::vector<core::Index3> queue;
  for (;;) {
    long long found = 0;
    auto reach = [&](const core::Index3& c) {
      open(c[0], c[1], c[2]) = 1;
      queue.push_back(c);
      if (owned.contains(c[0], c[1], c[2])) ++found;
    };
    for (const core::Index3& c : near) {
      if (open(c[0], c[1], c[2]) > 0) continue;
      core::Index3 n;
      for (int a = 0; a < 3 && open(c[0], c[1], c[2]) == 0; ++a)
        for (const int side : {-1, 1})
          if (joined(c, a, side, n) && open(n[0], n[1], n[2]) > 0) {
            reach(c);
            break;
          }
    }
    while (!queue.empty()) {
      const core::Index3 c = queue.back();
      queue.pop_back();
      core::Index3 n;
      for (int a = 0; a < 3; ++a)
        for (const int side : {-1, 1})
          if (joined(c, a, side, n) && open(n[0], n[1], n[2]) == 0 && phi(n[0], n[1], n[2]) >= 0) reach(n);
    }
    if (dec.sum(found) == 0) break;
    dec.fill_halo(open, 1);
  }
  long long closed = 0;
  for (const core::Index3& c : near)
    if (owned.contains(c[0], c[1], c[2]) && open(c[0], c[1], c[2]) == 0) {
      phi(c[0], c[1], c[2]) = -0.5 * dx;
      ++closed;
    }
  if (dec.sum(closed) > 0) dec.fill_halo(phi);
}
}  // namespace

void liquid_distance(const Particles& own, const Particles& halo, const DistanceRadii& radii, const Decomposition& dec,
                     const solids::FaceWeights* weights, Field& phi) {
  const double dx = dec.geometry().dx;
  const core::Index3& cells = dec.geometry().cells;
  const Vec3 size = dec.geometry().size();
  const Box3i owned = dec.owned(Stagger::Cell);
  // The cells within a kernel radius of a cell's centre: ring(R) cells
  // around it; the buckets reach the larger one.
  auto ring_of = [&](double radius) { return std::max(1, static_cast<int>(std::ceil(radius / dx - 0.5))); };
  const int ring = ring_of(std::max(radii.R, radii.R_far));
  // Cells of the owned box grown by the ring, bucketed by a counting sort.
  // Only the cells within a cell of a particle can be liquid or bound it
  // (`work`), and they read the buckets within the ring of them: both boxes
  // are cut to the particles' extent grown by as much, which leaves every
  // distance as it was (at 0.5 s the stirring box's particles reach 69 of
  // its 180 cells' height).
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (const Particles* ps : {&own, &halo})
    for (const Vec3& x : ps->position)
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], x[a]);
        hi[a] = std::max(hi[a], x[a]);
      }
  const Box3i spanned = core::cells_spanning(lo, hi, dx);  // empty without particles: every distance 1.5 dx
  const Box3i box = owned.grown(ring).clipped_to(spanned.grown(ring + 1));
  const Box3i work = owned.clipped_to(spanned.grown(1));
  const int nx = box.extent(0), ny = box.extent(1);
  auto bucket_of = [&](const Vec3& x) -> long long {
    int c[3];
    for (int a = 0; a < 3; ++a) {
      c[a] = floor_int(x[a] / dx);
      if (c[a] < box.lo[a] || c[a] >= box.hi[a]) return -1;
    }
    return (c[0] - box.lo[0]) +
           static_cast<long long>(nx) * ((c[1] - box.lo[1]) + static_cast<long long>(ny) * (c[2] - box.lo[2]));
  };
  // Counting sort of particle indices (4 bytes each: this runs at the
  // memory peak of a step) by bucket.
  std::vector<int> start(static_cast<size_t>(box.volume()) + 1, 0);
  const size_t total = own.size() + halo.size();
  auto position = [&](size_t n) -> const Vec3& {
    return n < own.size() ? own.position[n] : halo.position[n - own.size()];
  };
  for (size_t n = 0; n < total; ++n) {
    const long long b = bucket_of(position(n));
    if (b >= 0) ++start[b + 1];
  }
  for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  std::vector<unsigned> sorted(static_cast<size_t>(start.back()));
  // Fill by advancing each bucket's start, then shift the starts back: no
  // second offset array and no stored bucket per particle.
  for (size_t n = 0; n < total; ++n) {
    const long long b = bucket_of(position(n));
    if (b >= 0) sorted[start[b]++] = static_cast<unsigned>(n);
  }
  for (size_t c = start.size() - 1; c > 0; --c) start[c] = start[c - 1];
  start[0] = 0;
  auto bucket = [&](int ii, int jj, int kk) {
    return (ii - box.lo[0]) +
           static_cast<long long>(nx) * ((jj - box.lo[1]) + static_cast<long long>(ny) * (kk - box.lo[2]));
  };
  // |x - xbar| - r at the centre of cell (i,j,k); sw the summed weights.
  // An air cell's distance, xbar the mean of the particles within R
  // weighted by k(s) = (1 - s^2)^3 (Zhu & Bridson 2005; the surface stage's
  // level set, docs/surface.md). The paper's min_x |x - x_air| - r over the
  // particles of the six cells across its faces follows the single highest
  // particle: each jittered column got its own theta, and a still tank
  // moved at 3.5e-2 m/s. The mean follows a particle layer.
  // A container wall mirrors the liquid (the lattice goes on into it, as
  // in the surface stage): without the images the mean next to a wall
  // leans away from it and the surface sinks there.
  // The offsets from the centre of the particles within R, in the order
  // the sums take them (a buffer reused from cell to cell).
  std::vector<Vec3> within;
  // The cells of the ring around a cell that reach within R of its centre,
  // in the ring's order (z, y, x outermost to innermost). A cell whose box
  // lies wholly beyond R holds no particle within R: at R_far (1.625 dx,
  // ring 2) 68 of the 125 cells, half the particles the sum would read. The
  // gap along an axis is |o| - 1/2 cells for an offset o != 0; the margin
  // covers the rounding of a particle's bucket (floor(x / dx)) at a cell's
  // face. Leaving cells out keeps the order of the sums.
  auto cells_within = [&](double R) {
    const int reach = ring_of(R);
    const double reach2 = R * R / (dx * dx) * (1 + 1e-9);
    auto gap2 = [](int o) { return o == 0 ? 0.0 : (std::abs(o) - 0.5) * (std::abs(o) - 0.5); };
    std::vector<core::Index3> near;
    for (int c = -reach; c <= reach; ++c)
      for (int b = -reach; b <= reach; ++b)
        for (int a = -reach; a <= reach; ++a)
          if (gap2(a) + gap2(b) + gap2(c) <= reach2) near.push_back({a, b, c});
    return near;
  };
  const std::vector<core::Index3> near_R = cells_within(radii.R), near_far = cells_within(radii.R_far);
  auto averaged = [&](int i, int j, int k, double R, const std::vector<core::Index3>& near, double& sw) {
    const double R2 = R * R;
    const Vec3 c{(i + 0.5) * dx, (j + 0.5) * dx, (k + 0.5) * dx};
    sw = 0;
    Vec3 sx{};
    size_t m = 0;
    for (const core::Index3& o : near) {
      const int ii = i + o[0], jj = j + o[1], kk = k + o[2];
      int src[3] = {ii, jj, kk}, flip[3] = {0, 0, 0};  // flip: -1 about 0, +1 about L
      for (int a = 0; a < 3; ++a) {
        if (src[a] < 0) {
          src[a] = -src[a] - 1;
          flip[a] = -1;
        } else if (src[a] >= cells[a]) {
          src[a] = 2 * cells[a] - 1 - src[a];
          flip[a] = 1;
        }
      }
      const long long b = bucket(src[0], src[1], src[2]);
      if (within.size() < m + (start[b + 1] - start[b])) within.resize(2 * (m + (start[b + 1] - start[b])));
      // Most of the cells' particles lie beyond R (87% of the candidates
      // at R, counted on the 64^3 dam break): each is written, and the
      // count moves past it only when it lies within, so the within test,
      // which holds for candidates at random, takes no branch. Only cells
      // beyond a wall take the mirror.
      const bool mirrored = flip[0] | flip[1] | flip[2];
      for (int s = start[b]; s < start[b + 1]; ++s) {
        Vec3 x = position(sorted[s]);
        if (mirrored)
          for (int a = 0; a < 3; ++a)
            if (flip[a]) x[a] = (flip[a] < 0 ? 0.0 : 2 * size[a]) - x[a];
        const Vec3 d = x - c;
        within[m] = d;
        m += dot(d, d) < R2;
      }
    }
    for (size_t n = 0; n < m; ++n) {
      const Vec3& d = within[n];
      const double s2 = dot(d, d) / R2;
      if (s2 >= 1) continue;  // round-off at s = 1, where the weight is 0 anyway
      const double w = (1 - s2) * (1 - s2) * (1 - s2);
      sw += w;
      sx += w * d;
    }
    return sw > 0 ? core::norm((1 / sw) * sx) : 0.0;
  };
  phi.fill(1.5 * dx);
  for_each(work, [&](int i, int j, int k) {
    const long long self = bucket(i, j, k);
    if (start[self + 1] > start[self]) {  // a cell holding a particle is liquid
      phi(i, j, k) = -0.5 * dx;
      return;
    }
    // Only an air cell with a liquid cell across a face bounds the liquid.
    static constexpr int nb[6][3] = {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}};
    bool beside_liquid = false;
    for (const auto& o : nb) {
      const long long b = bucket(i + o[0], j + o[1], k + o[2]);
      beside_liquid = beside_liquid || start[b + 1] > start[b];
    }
    if (!beside_liquid) return;
    double sw = 0;
    const double mean = averaged(i, j, k, radii.R, near_R, sw);
    if (sw > 0) {
      phi(i, j, k) = std::clamp(mean - radii.r, 0.0, 1.5 * dx);
      return;
    }
    // No particle within R (the liquid cell across the face holds its
    // particles only on its far side: a surface close to its centre): the
    // same average over the wider R_far (params.hpp, far_kernel_radius), and
    // where even that is empty the nearest particle of the six cells across
    // the faces.
    const double far = averaged(i, j, k, radii.R_far, near_far, sw);
    if (sw > 0) {
      phi(i, j, k) = std::clamp(far - radii.r_far, 0.0, 1.5 * dx);
      return;
    }
    const Vec3 c{(i + 0.5) * dx, (j + 0.5) * dx, (k + 0.5) * dx};
    double best2 = 1e300;
    for (const auto& o : nb) {
      const long long b = bucket(i + o[0], j + o[1], k + o[2]);
      for (int s = start[b]; s < start[b + 1]; ++s) {
        const Vec3 d = position(sorted[s]) - c;
        best2 = std::min(best2, dot(d, d));
      }
    }
    phi(i, j, k) = std::clamp(std::sqrt(best2) - radii.r_nearest, 0.0, 1.5 * dx);
  });
  dec.fill_halo(phi);
  if (dec.halo() < 2) throw std::logic_error("liquid_distance: needs a halo of at least 2 cells");
  close_pockets(dec, weights, phi);
  // A liquid cell at a bulk surface whose centre lies above it (its
  // particles fill only its lower part) is air with its distance: the ghost
  // fluid can place a surface only between a liquid cell's centre and an
  // air cell's, so as liquid it put the surface at least half a cell above
  // its centre (a surface a quarter cell over a face read 0.26 dx high, and
  // a 1 m tank's first sloshing mode at 64 cells and 5 mm amplitude ran
  // 4.6% slow as the crest's cells changed state; docs/accuracy.md). The
  // averaged distance at a centre above the surface is the distance to
  // within 0.03 dx on a seeded lattice (docs/architecture.md), below it it
  // saturates at -r, so only its sign is used there. Only a bulk surface:
  // the two cells across every air face are liquid or a wall (which mirrors
  // the liquid: the crest of a wave at a wall), and liquid across at least
  // one. A sheet or a drop one or two cells thick stays liquid, and so does
  // a film on a wall,
  // since as air its velocity would be extrapolated from the bulk's rather
  // than carried by its own particles. Nor where a solid cuts a face (the
  // liquid's side of a solid is extend_into_solids' business). Decided on
  // the classification of the first pass, read from the filled halo, so
  // the result does not depend on the ranks.
  auto state = [&](int ii, int jj, int kk) {  // 1 liquid, 0 air, -1 beyond a wall
    if (ii < 0 || jj < 0 || kk < 0 || ii >= cells[0] || jj >= cells[1] || kk >= cells[2]) return -1;
    return phi(ii, jj, kk) < 0 ? 1 : 0;
  };
  std::vector<std::pair<core::Index3, double>> to_air;
  for_each(work, [&](int i, int j, int k) {
    if (phi(i, j, k) >= 0) return;
    bool bulk_face = false, bulk = true;
    for (int a = 0; a < 3 && bulk; ++a)
      for (const int side : {-1, 1}) {
        core::Index3 n1{i, j, k}, n2{i, j, k}, n3{i, j, k}, f{i, j, k};
        n1[a] += side;
        n2[a] -= side;
        n3[a] -= 2 * side;
        f[a] += side > 0 ? 1 : 0;
        if (n1[a] >= 0 && n1[a] < cells[a] && weights && (*weights)(a, f[0], f[1], f[2]) < 1) bulk = false;
        if (state(n1[0], n1[1], n1[2]) != 0) continue;
        const int s2 = state(n2[0], n2[1], n2[2]), s3 = state(n3[0], n3[1], n3[2]);
        bulk = bulk && s2 != 0 && s3 != 0;
        bulk_face = bulk_face || (s2 == 1 && s3 != 0);
      }
    if (!bulk_face || !bulk) return;
    double sw = 0;
    const double d = averaged(i, j, k, radii.R, near_R, sw) - radii.r;
    if (sw > 0 && d > 0) to_air.push_back({{i, j, k}, std::min(d, 1.5 * dx)});
  });
  if (dec.sum(static_cast<long long>(to_air.size())) == 0) return;
  for (const auto& [c, d] : to_air) phi(c[0], c[1], c[2]) = d;
  dec.fill_halo(phi);
}

}  // namespace ghostflip::flip
