#pragma once
// The stage contract. A time step is a pipeline of stages in the paper's
// order (sim/registry.cpp lists them): the FLIP core (liquid, P2G, forces,
// projection, G2P, advection, migration) always, and the effects a scene
// names (moving_solids, thin_sheets, ghost_mass, surface) where they belong.
// A stage owns its parameters (its TOML table, read by its own code), the
// halo it needs (declared in the registry), its PETSc log events, the
// stats.csv columns and progress items it reports, the particle attributes it
// adds (written to the frames unless Hidden) and the grid fields and meshes
// it writes. The writers in io/ and the frame loop know only this contract,
// so adding a stage touches neither. docs/architecture.md shows an example.
#include <array>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "decomposition/decomposition.hpp"
#include "src/grid/mac.hpp"
#include "src/particles/neighbour_grid.hpp"
#include "src/particles/particles.hpp"
#include "src/solids/solids.hpp"

class vtkPolyData;

namespace ghostflip::stage {

using core::Box3i;
using core::Index3;
using core::Vec3;
using decomposition::Decomposition;

/// Figures of the fluid fixed for a run.
struct Constants {
  grid::GridGeometry grid;
  double d0 = 0;          ///< initial particle spacing, dx / particles_per_cell
  double density = 1000;  ///< rho (kg/m^3)
  Vec3 gravity{0, -9.81, 0};
  /// Mass of a seeded particle, rho d0^3.
  double m0() const { return density * d0 * d0 * d0; }
};

/// What the stages of a step read and write, on one rank.
struct FluidState {
  /// Collective (the face weights use the halo boxes only, but the solids'
  /// geometry is the same on every rank). Allocates the grid fields.
  FluidState(const Decomposition& dec, const Constants& constants, solids::SolidGeometry solid_geometry);

  const Decomposition& dec;
  const Constants constants;
  particles::Particles particles;
  /// The mass P2G (Eq. 10) and the density (Eq. 11) weigh particles by: the
  /// ghost mass m_G when that stage runs (it sets this handle), else the
  /// stored mass.
  particles::Attribute transfer_mass;
  const std::vector<double>& transfer_masses() const {
    return transfer_mass ? particles[transfer_mass] : particles.mass;
  }
  solids::SolidGeometry solids;
  solids::FaceWeights weights;  ///< open fraction of each face
  grid::MacField u;             ///< face velocities of the substep
  grid::MacField u_old;         ///< u after P2G and extrapolation: FLIP's reference
  grid::MacField u_solid;       ///< solid velocity per face (effect moving_solids; else empty)
  /// rho / rho0 per face for the projection (Eq. 11 with the ghost mass,
  /// ghost_mass.pressure); empty: the constant density.
  grid::MacField face_density;
  grid::Field phi;  ///< liquid cells (< 0) and the air cells' interface distance
  grid::Field q;    ///< scaled pressure p kick_dt / rho of the last projection
  double time = 0;  ///< start of the current substep (s)
  double dt = 0;    ///< the current substep (s)
  /// The interval the substep's forces act over: leapfrog (time.scheme)
  /// takes the particle velocities as half a substep behind the positions,
  /// so a kick spans half of the last substep and half of this one (half of
  /// this one on the first); symplectic Euler, the substep itself.
  double kick_dt = 0;
  double last_dt = 0;          ///< the previous substep (s); 0: none yet
  bool output_follows = true;  ///< a frame is written after this substep
  long long steps = 0;         ///< substeps completed
  /// A neighbour grid over this substep's particles, owned ones first in
  /// their order, then halo copies of the points within shared_grid_reach
  /// (m) of the owned region, left by a stage for the one that runs right
  /// after it: the sheet stage leaves its grid when its pass changed no
  /// particle, and the ghost-mass stage sums over it instead of gathering
  /// a halo and bucketing the same points again. Simulation::step drops it
  /// once that next stage has run, so no later stage sees stale positions.
  std::shared_ptr<const particles::NeighbourGrid> shared_grid;
  double shared_grid_reach = 0;
};

/// One stats.csv column of a stage, and how the progress line shows it.
struct Column {
  Column(std::string name_, std::string label_ = "", std::string unit_ = "", int digits_ = 5, bool headline_ = false)
      : name(std::move(name_)),
        label(std::move(label_)),
        unit(std::move(unit_)),
        digits(digits_),
        headline(headline_) {}
  std::string name;       ///< stats.csv header
  std::string label;      ///< in the progress line ("thin"); empty: not shown
  std::string unit;       ///< after the value in the progress line ("m^2")
  int digits = 5;         ///< significant digits in the progress line (stats.csv: all)
  bool headline = false;  ///< on the frame's line, else on the stage's own line
};

/// A grid field written into every HDF5 frame (/<group>/<name>) and listed in
/// the XDMF series <scene>_<series>.xmf.
struct GridOutput {
  enum class Centring { Cell, Node };
  enum class Type { Float64, UInt8 };
  /// A field `name` of `series`, in `group`; the rest is filled by the stage.
  static GridOutput named(std::string series_, std::string group_, std::string name_) {
    GridOutput o;
    o.series = std::move(series_);
    o.group = std::move(group_);
    o.name = std::move(name_);
    return o;
  }
  std::string series, group, name;
  Centring centring = Centring::Cell;
  Type type = Type::Float64;
  Index3 cells{0, 0, 0};       ///< cells of the lattice (Node: one more point per axis)
  double spacing = 0;          ///< lattice spacing (m), origin at 0
  Box3i owned;                 ///< this rank's points, in lattice indices
  std::vector<double> values;  ///< the owned points' values, x fastest (level_sets: held's)
  /// Stage::level_sets only: the points `values` covers, owned and the
  /// neighbours' next to them (a sign change across ranks shows on both).
  Box3i held;
};

/// A surface mesh piece of this rank, written as a VTK poly data series
/// (<series>.pvd, <series>_<frame>.pvtp, <series>/<series>_<frame>_<rank>.vtp).
struct MeshOutput {
  std::string series;
  vtkPolyData* piece = nullptr;
};

/// What a stage carries from one substep to the next besides the particles
/// and FluidState: a checkpoint stores it, a restart restores it (on any
/// rank count). A stage names each such member once, in Stage::carry; the
/// same call saves and restores it, so the two cannot drift apart.
class Carry {
 public:
  virtual ~Carry() = default;
  /// A value that every rank holds the same (a global counter, Eq. 16's
  /// target mass); saving checks that they agree.
  virtual void number(const std::string& name, double& v) = 0;
  /// The same for a value that a checkpoint written before it existed
  /// lacks: restoring such a checkpoint leaves v as it is.
  virtual void optional_number(const std::string& name, double& v) { number(name, v); }
  virtual void count(const std::string& name, long long& v) = 0;
  void flag(const std::string& name, bool& b) {
    long long v = b ? 1 : 0;
    count(name, v);
    b = v != 0;
  }
  /// A grid field over this rank's ghosted box (allocated): saved as the
  /// lattice of every rank's owned values, restored on the ghosted box (the
  /// halo from its owners' values).
  virtual void field(const std::string& name, grid::Field& f) = 0;
};

/// A stage's parameters as read from its TOML table.
struct StageParams {
  virtual ~StageParams() = default;
};

class Stage {
 public:
  enum class When { Substep, Frame };
  virtual ~Stage() = default;

  /// Its name in the registry (an effect's name, or the core stage's).
  virtual std::string name() const = 0;
  /// Its item of the pipeline line: what it does and the parameters that
  /// shape it (printed at start and stored in every output file).
  virtual std::string describe() const = 0;
  /// Substep stages run in every substep, Frame stages before each written frame.
  virtual When when() const { return When::Substep; }
  /// Once, after every stage is built: find what other stages provide (their
  /// particle attributes, the transfer mass). Not collective.
  virtual void connect(FluidState& /*state*/) {}
  /// The stage's work. Collective.
  virtual void run(FluidState& state) = 0;
  /// Largest substep the stage allows (s). Collective.
  virtual double max_dt(const FluidState& /*state*/) const { return std::numeric_limits<double>::infinity(); }

  /// Its stats.csv columns, and their values since the last call (one frame),
  /// in that order. values() is collective.
  virtual std::vector<Column> columns() const { return {}; }
  virtual std::vector<double> values(const FluidState& /*state*/) { return {}; }
  /// A remark for the progress line after values() (empty: none).
  virtual std::string note() const { return {}; }
  /// Grid fields and meshes for the frame being written. Collective; the same
  /// list on every rank.
  virtual std::vector<GridOutput> grid_outputs(const FluidState& /*state*/) const { return {}; }
  virtual std::vector<MeshOutput> meshes() const { return {}; }
  /// The level sets of the frame being written for the OpenVDB output
  /// (io/vdb_writer.hpp): node lattices of level set values (m, negative
  /// inside, origin at 0) over `held`, this rank's owned nodes and one layer
  /// of its neighbours'; `name` names the grid. Collective; the same list on
  /// every rank.
  virtual std::vector<GridOutput> level_sets(const FluidState& /*state*/) const { return {}; }
  /// Names, in c, every member that outlives a substep and is not derived
  /// from the particles at the next one (warm starts, counters, Eq. 16's
  /// target); a restart that misses one differs from the run it continues
  /// (tests/scripts/restart.py compares them bit for bit). Not collective.
  virtual void carry(Carry& /*c*/, FluidState& /*state*/) {}
};

}  // namespace ghostflip::stage
