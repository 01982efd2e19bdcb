#pragma once
// PETSc log events of the phases of a step, so that -log_view shows where a
// step spends its time, per rank.
#include <petsclog.h>

namespace ghostflip {

struct Events {
  PetscLogEvent advect, migrate, halo, liquid, p2g, extrapolate, forces, pressure_build, pressure_solve, g2p, output,
      sheet_covariance, sheet_candidates, sheet_insertion, sheet_removal, ghost_mass, surface_level_set, surface_mesh,
      surface_write, solids;
  /// Registers the events on first use (after PetscInitialize).
  static const Events& get();
};

/// Scoped log event: begins on construction, ends on destruction.
struct Phase {
  PetscLogEvent e;
  explicit Phase(PetscLogEvent ev) : e(ev) { PetscLogEventBegin(e, 0, 0, 0, 0); }
  ~Phase() { PetscLogEventEnd(e, 0, 0, 0, 0); }
  Phase(const Phase&) = delete;
  Phase& operator=(const Phase&) = delete;
};

}  // namespace ghostflip
