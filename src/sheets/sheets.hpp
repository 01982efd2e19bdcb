#pragma once
// Thin-sheet preservation (paper section 3.1, after Ando & Tsuruno): find thin
// particles by the anisotropy of their neighbourhood (Eq. 1-4), collect
// candidate midpoints of thin pairs that move apart over holes (Eq. 5-7),
// insert a minimal set of them greedily (Eq. 8-9), and remove inserted
// particles that are no longer needed (Eq. 13-14), giving their mass back.
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "src/config/config.hpp"
#include "src/core/log.hpp"
#include "src/particles/neighbour_grid.hpp"
#include "src/stage/stage.hpp"

namespace ghostflip::sheets {

using core::Vec3;
using decomposition::Decomposition;
using particles::Attribute;
using particles::Particles;

/// Parameters of the thin-sheet stage ([sheets], paper Table 1; lengths in
/// units of d0).
struct SheetParams : stage::StageParams {
  double alpha1 = 4.0;          ///< W_smooth radius of covariance and density (Eq. 1-3, 11)
  double alpha2 = 0.2;          ///< thin when sigma3 <= alpha2 * sigma1
  double alpha3 = 0.8;          ///< minimum pair distance, empty radius around a candidate (Eq. 5, 6)
  double alpha4 = 3.5;          ///< maximum pair distance (Eq. 5)
  double alpha6 = 0.2;          ///< removal density threshold, times rho0 (Eq. 13)
  double alpha7 = 0.2;          ///< removal distance (Eq. 14)
  bool removal_both = false;    ///< remove only when Eq. 13 and Eq. 14 hold (default: either)
  long long max_particles = 0;  ///< particle budget, 0 = none
};
/// Reads [sheets] (null: absent, the defaults). Throws core::InputError.
SheetParams parse_sheets(const config::Table* table);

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

/// The stage (effect thin_sheets). Adds the particle attributes thin,
/// sigma_ratio (sigma3/sigma1), inserted, source_a, source_b (ids, -1 for
/// seeded particles) and share_a (the fraction of an inserted particle's mass
/// that came from source_a). Mass mode `split` (the paper's "existing
/// method"): the new particle takes (m_a + m_b)/3 and a, b keep 2/3 of
/// theirs; with the ghost-mass stage the density weighs by m_G instead.
/// Columns thin, inserted, removed, budget_reached, inserted_mass_min,
/// inserted_mass_mean. Events gfSheetCovariance, gfSheetRemoval,
/// gfSheetCandidates, gfSheetInsertion.
class SheetStage : public stage::Stage {
 public:
  /// Collective (ids and rho0 are global).
  SheetStage(const SheetParams& params, const stage::Constants& constants, const Decomposition& dec, Particles& p);
  /// Ghost cells it needs: its halo particles reach alpha1 d0 beyond the owned region.
  static int halo_cells(const SheetParams& params, const stage::Constants& c) {
    return static_cast<int>(std::ceil(params.alpha1 * c.d0 / c.grid.dx));
  }

  std::string name() const override { return "thin_sheets"; }
  std::string describe() const override;
  void connect(stage::FluidState& s) override;
  void run(stage::FluidState& s) override;
  std::vector<stage::Column> columns() const override;
  std::vector<double> values(const stage::FluidState& s) override;
  void carry(stage::Carry& c, stage::FluidState& s) override;
  std::string note() const override;

  /// One pass on p: anisotropy and density, removal, candidates, insertion.
  /// Collective. The inserted set and masses do not depend on the number of
  /// ranks: candidates are gathered and selected identically on every rank.
  /// exact_ratio = false (no frame is written after this pass): particles
  /// that a cheap bound shows far from thin keep that lower bound as
  /// sigma_ratio instead of the eigenvalue ratio; the thin flags are the same.
  /// keep (not null): when the pass inserted and removed nothing, receives
  /// its neighbour grid over the owned particles (in their order) and their
  /// halo copies within alpha1 d0, buckets of alpha1 d0 / 2; else left alone.
  SheetReport pass(Particles& p, bool exact_ratio = true,
                   std::shared_ptr<const particles::NeighbourGrid>* keep = nullptr);
  /// The density (Eq. 11) weighs particles by this attribute (the ghost mass,
  /// paper section 3.2) instead of the stored mass, which stays the split
  /// bookkeeping. Empty: the stored mass.
  void set_density_mass(Attribute a) { density_mass_ = a; }
  /// The solids and container walls: they support the particles near them
  /// (the covariance and density see the solid as filled with liquid at
  /// rest, so a film lying on a wall is not a sheet), and no particle is
  /// inserted into them. Null (tests of free sheets): no walls at all.
  void set_solids(const solids::SolidGeometry* s) { solids_ = s; }
  /// The bulk shortcut of the covariance (settle_interior): on by default;
  /// off, every particle takes the sums (tests compare the two).
  void set_interior_shortcut(bool on) { interior_shortcut_ = on; }

  /// Rest density rho0 (Eq. 11 in the seeded lattice).
  double rho0() const { return rho0_; }
  /// Insertions of the last pass (all ranks' ones, on every rank).
  const std::vector<Insertion>& last_insertions() const { return last_; }
  /// Eq. 11 density of each owned particle, from the last pass.
  const std::vector<double>& density() const { return density_; }

 private:
  struct Neighbours;  // own + halo particles and one grid over them, shared by the passes of a run
  struct Candidate;
  void anisotropy(Particles& p, const Neighbours& nb, bool exact_ratio);
  /// The bulk shortcut of anisotropy(): settles the particles in interior
  /// cells (ratio 1, not thin, density rho0); returns which still need the sums.
  std::vector<char> settle_interior(Particles& p, const Neighbours& nb);
  /// Cells of a box around the owned region whose 2R+1 cube of cells all hold
  /// a particle or lie in a wall or solid (the bulk interior), for the
  /// shortcut of anisotropy().
  std::vector<unsigned char> interior_cells(const Neighbours& nb, core::Box3i& box) const;
  /// Decides the removals (Eq. 13-14), returns their mass to the sources and
  /// marks the removed particles in `dead` (indexed like nb); they stay in
  /// place until the candidates have been found.
  long long remove(Particles& p, const Neighbours& nb, std::vector<char>& dead);
  /// Eq. 5-7 and the Eq. 11 density of every candidate midpoint, from all ranks.
  std::vector<Candidate> candidates(Particles& p, const Neighbours& nb, const std::vector<char>& dead);
  void compact_removed(Particles& p, const std::vector<char>& dead);
  /// Eq. 8-9: the greedy selection over the (sorted, unique) candidates.
  std::vector<size_t> select(const std::vector<Candidate>& all, long long count, SheetReport& rep) const;
  void insert(Particles& p, const std::vector<Candidate>& all, const std::vector<size_t>& chosen);

  const Decomposition& dec_;
  SheetParams prm_;
  double d0_, dx_, m0_, rho0_ = 0;
  std::int64_t next_id_ = 0;
  Attribute thin_, ratio_, inserted_, src_a_, src_b_, share_;
  Attribute density_mass_;
  std::vector<double> density_;
  std::vector<Insertion> last_;
  const solids::SolidGeometry* solids_ = nullptr;
  bool interior_shortcut_ = true;
  long long frame_inserted_ = 0, frame_removed_ = 0;  // since the last values()
  bool frame_budget_ = false, last_budget_ = false;
  core::Event covariance_event_{"gfSheetCovariance"}, removal_event_{"gfSheetRemoval"},
      candidates_event_{"gfSheetCandidates"}, insertion_event_{"gfSheetInsertion"};
};

}  // namespace ghostflip::sheets
