#include "src/core/events.hpp"

namespace ghostflip {

const Events& Events::get() {
  static Events e = [] {
    Events ev{};
    PetscClassId cid;
    PetscClassIdRegister("ghostflip", &cid);
    PetscLogEventRegister("gfAdvect", cid, &ev.advect);
    PetscLogEventRegister("gfMigrate", cid, &ev.migrate);
    PetscLogEventRegister("gfHaloParticles", cid, &ev.halo);
    PetscLogEventRegister("gfLiquid", cid, &ev.liquid);
    PetscLogEventRegister("gfP2G", cid, &ev.p2g);
    PetscLogEventRegister("gfExtrapolate", cid, &ev.extrapolate);
    PetscLogEventRegister("gfForces", cid, &ev.forces);
    PetscLogEventRegister("gfPressureBuild", cid, &ev.pressure_build);
    PetscLogEventRegister("gfPressureSolve", cid, &ev.pressure_solve);
    PetscLogEventRegister("gfG2P", cid, &ev.g2p);
    PetscLogEventRegister("gfOutput", cid, &ev.output);
    PetscLogEventRegister("gfSheetCovariance", cid, &ev.sheet_covariance);
    PetscLogEventRegister("gfSheetCandidates", cid, &ev.sheet_candidates);
    PetscLogEventRegister("gfSheetInsertion", cid, &ev.sheet_insertion);
    PetscLogEventRegister("gfSheetRemoval", cid, &ev.sheet_removal);
    PetscLogEventRegister("gfGhostMass", cid, &ev.ghost_mass);
    PetscLogEventRegister("gfSurfaceLevelSet", cid, &ev.surface_level_set);
    PetscLogEventRegister("gfSurfaceMesh", cid, &ev.surface_mesh);
    PetscLogEventRegister("gfSurfaceWrite", cid, &ev.surface_write);
    PetscLogEventRegister("gfSolids", cid, &ev.solids);
    return ev;
  }();
  return e;
}

}  // namespace ghostflip
