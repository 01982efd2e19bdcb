#pragma once
// The surface stage is built into the VTK module (ghostflip_vtk.so, beside
// the executable) with the mesh writer's pieces (io/vtk_piece.hpp), not into
// the executable: a run whose pipeline has no surface effect never loads
// VTK, whose libraries hold about 24 MiB per node once loaded
// (docs/performance.md, "Where each byte goes"). Programs that link the
// module's objects themselves (the tests) use them directly.
#include <memory>

#include "src/surface/params.hpp"

namespace ghostflip::surface {

/// The surface stage (surface.hpp) from the VTK module. Collective. Throws
/// core::InputError when the module cannot be loaded.
std::unique_ptr<stage::Stage> make_stage(const SurfaceParams& params, const stage::Constants& constants,
                                         const decomposition::Decomposition& dec, particles::Particles& p);

}  // namespace ghostflip::surface

/// The module's entry point (surface.cpp): a new SurfaceStage.
extern "C" ghostflip::stage::Stage* ghostflip_vtk_make_surface_stage(const ghostflip::surface::SurfaceParams& params,
                                                                     const ghostflip::stage::Constants& constants,
                                                                     const ghostflip::decomposition::Decomposition& dec,
                                                                     ghostflip::particles::Particles& p);
