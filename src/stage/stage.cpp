#include "src/stage/stage.hpp"

#include <utility>

namespace ghostflip::stage {

FluidState::FluidState(const Decomposition& d, const Constants& c, solids::SolidGeometry solid_geometry)
    : dec(d),
      constants(c),
      solids(std::move(solid_geometry)),
      weights(solids::compute_face_weights(solids, d)),
      u(d.make_mac()),
      u_old(d.make_mac()),
      phi(d.make_field(grid::Stagger::Cell, 1.0)),
      q(d.make_field(grid::Stagger::Cell, 0.0)) {}

}  // namespace ghostflip::stage
