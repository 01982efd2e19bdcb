#include "src/surface/factory.hpp"

#include <string>

#include "src/core/error.hpp"
#include "src/core/module.hpp"

// Weak: defined where the module's objects are linked in (the tests), null
// in the executable, which loads the module instead.
#pragma weak ghostflip_vtk_make_surface_stage

namespace ghostflip::surface {

std::unique_ptr<stage::Stage> make_stage(const SurfaceParams& params, const stage::Constants& constants,
                                         const decomposition::Decomposition& dec, particles::Particles& p) {
  auto* make = &ghostflip_vtk_make_surface_stage;
  std::string why;
  if (!make) {
    try {
      make = core::module_symbol<decltype(&ghostflip_vtk_make_surface_stage)>(
          "ghostflip_vtk", "ghostflip_vtk_make_surface_stage", "effect \"surface\"");
    } catch (const core::InputError& e) {
      why = e.what();
    }
  }
  // Every rank stops if one cannot load it (a node without the file): the
  // stage's constructor is collective.
  const long long failed = dec.sum(static_cast<long long>(make == nullptr));
  if (failed > 0)
    throw core::InputError(!why.empty()
                               ? why
                               : "effect \"surface\": " + std::to_string(failed) + " of " + std::to_string(dec.size()) +
                                     " ranks cannot load the module ghostflip_vtk.so (their message names "
                                     "where they looked)");
  return std::unique_ptr<stage::Stage>(make(params, constants, dec, p));
}

}  // namespace ghostflip::surface
