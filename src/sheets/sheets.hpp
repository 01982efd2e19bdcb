#pragma once
// Thin-sheet preservation (paper section 3.1, after Ando & Tsuruno): find thin
// particles by the anisotropy of their neighbourhood (Eq. 1-4), collect
// candidate midpoints of thin pairs that move apart over holes (Eq. 5-7),
// insert a minimal set of them greedily (Eq. 8-9), and remove inserted
// particles that are no longer needed (Eq. 13-14), giving their mass back.
#include <cstdint>
#include <functional>
#include <vector>

#include "decomposition/decomposition.hpp"
#include "src/scene/scene.hpp"

namespace ghostflip {

/// W_smooth(r, h) = 1 - |r|^2/h^2 for |r| <= h (Eq. 3), from |r|^2.
inline double w_smooth(double r2, double h) {
  const double h2 = h * h;
  return r2 <= h2 ? 1.0 - r2 / h2 : 0.0;
}

/// One inserted particle and the pair it came from (kept for tests and output).
struct Insertion {
  std::int64_t id = 0, source_a = 0, source_b = 0;
  Vec3 position, pa, pb, ua, ub;
  double density = 0;
};

struct SheetReport {
  long long inserted = 0, removed = 0;  ///< global counts of this pass
  bool budget_reached = false;
};

/// The stage. Adds the particle attributes thin, sigma_ratio (sigma3/sigma1),
/// inserted, source_a, source_b (ids, -1 for seeded particles) and share_a
/// (the fraction of an inserted particle's mass that came from source_a).
/// Mass mode `split` (the paper's "existing method"): the new particle takes
/// (m_a + m_b)/3 and a, b keep 2/3 of theirs.
class SheetStage {
 public:
  /// Collective (ids and rho0 are global).
  SheetStage(const Scene& scene, const Decomposition& dec, Particles& p);

  /// One pass: anisotropy and density, removal, candidates, insertion.
  /// Collective. The inserted set and masses do not depend on the number of
  /// ranks: candidates are gathered and selected identically on every rank.
  /// exact_ratio = false (no frame is written after this pass): particles
  /// that a cheap bound shows far from thin keep that lower bound as
  /// sigma_ratio instead of the eigenvalue ratio; the thin flags are the same.
  SheetReport run(Particles& p, bool exact_ratio = true);

  /// Rest density rho0 (Eq. 11 in the seeded lattice).
  double rho0() const { return rho0_; }
  /// Insertions of the last run (all ranks' ones, on every rank).
  const std::vector<Insertion>& last_insertions() const { return last_; }
  /// Eq. 11 density of each owned particle, from the last run.
  const std::vector<double>& density() const { return density_; }
  /// Where a new particle may go (the simulation excludes solids).
  void set_valid_position(std::function<bool(const Vec3&)> f) { valid_position_ = std::move(f); }
  /// The density (Eq. 11) weighs particles by this attribute (the ghost mass,
  /// paper section 3.2) instead of the stored mass, which stays the split
  /// bookkeeping.
  void set_density_mass(size_t slot) { density_slot_ = static_cast<long>(slot); }
  /// Keeps each particle's covariance (Eq. 1-2) of the last exact run in six
  /// non-output attributes covariance_xx, _yy, _zz, _xy, _xz, _yz (in that
  /// slot order; returns the first slot), zero where the stage skipped the
  /// particle as bulk interior. The surface stage shapes its kernels by it.
  size_t keep_covariance(Particles& p);

 private:
  struct Neighbours;  // own + halo particles and one grid over them, shared by the passes of a run
  void anisotropy(Particles& p, const Neighbours& nb, bool exact_ratio);
  /// Decides the removals (Eq. 13-14) and returns their mass; the removed
  /// particles stay in place, marked in `dead` (indexed like nb), until the
  /// candidates have been found.
  long long remove(Particles& p, const Neighbours& nb, std::vector<char>& dead);
  long long insert(Particles& p, const Neighbours& nb, const std::vector<char>& dead, SheetReport& rep);

  const Scene& scene_;
  const Decomposition& dec_;
  SheetParams prm_;
  double d0_, rho0_ = 0;
  std::int64_t next_id_ = 0;
  size_t a_thin_, a_ratio_, a_inserted_, a_src_a_, a_src_b_, a_share_;
  std::vector<double> density_;
  std::vector<Insertion> last_;
  std::function<bool(const Vec3&)> valid_position_;
  long density_slot_ = -1;
  long cov_slot_ = -1;
};

}  // namespace ghostflip
