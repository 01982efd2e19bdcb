// Halo particles: copies of the particles of neighbouring ranks that lie
// within a radius of this rank's owned region, for neighbour queries.
#include "decomposition/decomposition.hpp"

namespace ghostflip::decomposition {

Particles Decomposition::gather_halo_particles(const Particles& p, double radius) const {
  Particles halo = p.empty_like();  // the same attributes in the same order
  const int n = static_cast<int>(neighbours_.size());
  if (n == 0) return halo;
  std::vector<std::pair<Vec3, Vec3>> region(n);
  for (int s = 0; s < n; ++s) {
    region[s] = owned_region(neighbours_[s]);
    for (int a = 0; a < 3; ++a) {
      region[s].first[a] -= radius;
      region[s].second[a] += radius;
    }
  }
  const auto [mylo, myhi] = owned_region(rank_);
  const size_t rec = p.packed_bytes();
  std::vector<std::vector<char>> send(n);
  for (size_t i = 0; i < p.size(); ++i) {
    const Vec3& x = p.position[i];
    bool near_edge = false;
    for (int a = 0; a < 3; ++a) near_edge = near_edge || x[a] - mylo[a] < radius || myhi[a] - x[a] <= radius;
    if (!near_edge) continue;
    for (int s = 0; s < n; ++s) {
      const auto& [lo, hi] = region[s];
      if (x.x >= lo.x && x.x < hi.x && x.y >= lo.y && x.y < hi.y && x.z >= lo.z && x.z < hi.z) {
        auto& buf = send[s];
        const size_t off = buf.size();
        buf.resize(off + rec);
        p.pack(i, buf.data() + off);
      }
    }
  }
  std::vector<std::vector<char>> recv;
  exchange(send, recv);
  for (const auto& b : recv)
    for (size_t off = 0; off < b.size(); off += rec) halo.unpack_append(b.data() + off);
  return halo;
}

}  // namespace ghostflip::decomposition
