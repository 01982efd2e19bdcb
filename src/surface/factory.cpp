#include "src/surface/factory.hpp"

#include "src/core/module.hpp"

// Weak: defined where the module's objects are linked in (the tests), null
// in the executable, which loads the module instead.
#pragma weak ghostflip_vtk_make_surface_stage

namespace ghostflip::surface {

std::unique_ptr<stage::Stage> make_stage(const SurfaceParams& params, const stage::Constants& constants,
                                         const decomposition::Decomposition& dec, particles::Particles& p) {
  auto* make = &ghostflip_vtk_make_surface_stage;
  if (!make)
    make = core::module_symbol<decltype(&ghostflip_vtk_make_surface_stage)>(
        "ghostflip_vtk", "ghostflip_vtk_make_surface_stage", "effect \"surface\"");
  return std::unique_ptr<stage::Stage>(make(params, constants, dec, p));
}

}  // namespace ghostflip::surface
