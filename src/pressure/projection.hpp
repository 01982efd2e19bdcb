#pragma once
// The projection stage (paper section 3, step 6's pressure solve): the
// pressure solve on the liquid cells, then the faces not next to a liquid
// cell extrapolated from the projected ones.
#include "src/core/log.hpp"
#include "src/pressure/pressure.hpp"
#include "src/stage/stage.hpp"

namespace ghostflip::pressure {

/// gfPressureBuild, gfPressureSolve, gfExtrapolate. Column
/// pressure_iterations (mean per solve over the frame). Grid fields pressure
/// (Pa) and divergence (1/s) when asked (output.grid).
class ProjectionStage : public stage::Stage {
 public:
  /// layers: faces of extrapolation into the air (the halo bounds it).
  /// separating_walls: the liquid separates from the container walls where
  /// they would pull it (SeparatingWalls, physics.separating_walls); a wall
  /// holds while it pushes with more than separation_head cells of
  /// hydrostatic head (physics.separation_head).
  ProjectionStage(const Decomposition& dec, int layers, bool write_pressure, bool write_divergence,
                  bool separating_walls, double separation_head);
  std::string name() const override { return "projection"; }
  std::string describe() const override { return "pressure (KSP prefix pressure_), extrapolate"; }
  void run(stage::FluidState& s) override;
  std::vector<stage::Column> columns() const override;
  std::vector<double> values(const stage::FluidState& s) override;
  void carry(stage::Carry& c, stage::FluidState&) override {
    c.count("solves", solves_);
    c.count("iterations", iterations_);
    // A checkpoint written before the separating walls lacks it.
    double separated = static_cast<double>(separated_);
    c.optional_number("separated", separated);
    separated_ = static_cast<long long>(separated);
  }
  std::vector<stage::GridOutput> grid_outputs(const stage::FluidState& s) const override;
  const ProjectionStats& last() const { return last_; }

 private:
  const MacField* solid_velocity(const stage::FluidState& s) const { return s.u_solid.empty() ? nullptr : &s.u_solid; }
  PressureSolver solver_;
  int layers_;
  bool write_pressure_, write_divergence_, separating_walls_;
  double separation_head_;
  ProjectionStats last_;
  long long solves_ = 0, iterations_ = 0, separated_ = 0;  // since the last values()
  core::Event extrapolate_{"gfExtrapolate"};
};

}  // namespace ghostflip::pressure
