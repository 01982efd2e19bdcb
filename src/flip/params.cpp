#include "src/flip/params.hpp"

namespace ghostflip::flip {

FlipParams parse_flip(const config::Table& root) {
  FlipParams p;
  const auto t = root.table("flip", "the FLIP core: transfers, seeding, free surface");
  if (!t) return p;
  p.flip_ratio = t->number("flip_ratio", p.flip_ratio, {0, 1}, "FLIP/PIC blend of G2P over ratio_time");
  p.ratio_time = t->number("ratio_time", p.ratio_time, config::positive(1),
                           "s: a substep dt blends with flip_ratio^(dt / ratio_time) (the paper's dt, Table 1)");
  const std::string k =
      t->string("kernel", "trilinear", "P2G kernel (\"sharp\": the paper's W_sharp, Eq. 12)", {"trilinear", "sharp"});
  p.kernel = k == "sharp" ? transfer::Kernel::Sharp : transfer::Kernel::Trilinear;
  p.sharp_radius = t->number("sharp_radius", p.sharp_radius, config::positive(4),
                             "alpha5: W_sharp and ghost density radius, units of d0");
  p.sharp_clamp =
      t->number("sharp_clamp", p.sharp_clamp, config::positive(1), "W_sharp is evaluated at |r| >= sharp_clamp * h");
  p.particles_per_axis =
      static_cast<int>(t->integer("particles_per_cell", p.particles_per_axis, 1, 4, "particles per cell and axis"));
  p.jitter = t->number("jitter", p.jitter, {0, 0.5}, "seed jitter, fraction of d0");
  p.seed = t->integer("seed", p.seed, 0, 1LL << 62, "seed of the jitter");
  p.particle_radius = t->number(
      "particle_radius", p.particle_radius, {0, 4},
      "r of the free-surface distance, units of d0 (0: calibrated to put a seeded lattice's surface on its face)");
  p.distance_radius =
      t->number("distance_radius", p.distance_radius, {0, 4},
                "R of the free-surface distance's averaging, units of d0 (0: n/2 + 1 for n particles per axis, >= 2)");
  return p;
}

double calibrated_radius(int n, double R, double height) {
  // Units of d0; the surface is y = 0, the layers lie at y = -(k + 1/2) and
  // the air cell's centre at y = height, over a cell centre laterally
  // (x = z = n/2 against particles at i + 1/2).
  const double c = height;
  const int reach = static_cast<int>(std::ceil(R)) + n + 1;
  double sw = 0, sy = 0;
  for (int k = 0; k <= reach; ++k)
    for (int j = -reach; j <= reach; ++j)
      for (int i = -reach; i <= reach; ++i) {
        const double dxp = i + 0.5 - n / 2.0, dy = -(k + 0.5) - c, dz = j + 0.5 - n / 2.0;
        const double s2 = (dxp * dxp + dy * dy + dz * dz) / (R * R);
        if (s2 >= 1) continue;
        const double w = (1 - s2) * (1 - s2) * (1 - s2);
        sw += w;
        sy += w * dy;
      }
  // By symmetry xbar lies straight below the centre.
  return -sy / sw - c;
}

}  // namespace ghostflip::flip
