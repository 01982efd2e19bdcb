#include "src/sim/registry.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "src/flip/stages.hpp"
#include "src/ghost_mass/ghost_mass.hpp"
#include "src/pressure/projection.hpp"
#include "src/pressure/volume.hpp"
#include "src/sheets/sheets.hpp"
#include "src/surface/factory.hpp"

namespace ghostflip::sim {

transfer::P2GKernel p2g_kernel(const scene::Scene& s) {
  return {s.flip.kernel, s.flip.sharp_radius * s.constants.d0, s.flip.sharp_clamp};
}

int extrapolation_layers(const scene::Scene& s, const stage::FluidState& st) {
  // The fastest particle's path reaches substep_cfl cells from the liquid.
  return std::min(st.dec.halo(), static_cast<int>(std::ceil(s.time.substep_bound())) + 2);
}

namespace {

Entry core_stage(std::string name,
                 std::function<std::unique_ptr<stage::Stage>(const scene::Scene&, stage::FluidState&)> make,
                 std::function<int(const scene::Scene&)> halo = nullptr) {
  Entry e;
  e.spec.name = std::move(name);
  e.make = std::move(make);
  e.halo = std::move(halo);
  return e;
}

Entry moving_solids() {
  Entry e;
  e.spec = {"moving_solids",
            true,
            "solids move as their velocity, angular_velocity or keyframes say",
            "",
            {},
            [](const config::Table*, const scene::ParseContext& ctx) -> std::shared_ptr<const stage::StageParams> {
              if (ctx.solids.moving.empty() && !ctx.root.describing())
                ctx.root.error("effects",
                               "effect \"moving_solids\" with no solid that moves (give a solid a velocity, an "
                               "angular_velocity or keyframes)");
              return nullptr;
            }};
  e.make = [](const scene::Scene& s, stage::FluidState& st) {
    return std::make_unique<flip::MovingSolidsStage>(st, s.time.cfl);
  };
  return e;
}

Entry thin_sheets() {
  Entry e;
  e.spec = {"thin_sheets",
            true,
            "thin-sheet preservation (paper section 3.1, Eq. 1-9, 13-14)",
            "sheets",
            {},
            [](const config::Table* t, const scene::ParseContext&) -> std::shared_ptr<const stage::StageParams> {
              return std::make_shared<sheets::SheetParams>(sheets::parse_sheets(t));
            }};
  e.halo = [](const scene::Scene& s) {
    return sheets::SheetStage::halo_cells(s.params<sheets::SheetParams>("thin_sheets"), s.constants);
  };
  e.make = [](const scene::Scene& s, stage::FluidState& st) {
    return std::make_unique<sheets::SheetStage>(s.params<sheets::SheetParams>("thin_sheets"), s.constants, st.dec,
                                                st.particles);
  };
  return e;
}

Entry ghost_mass() {
  Entry e;
  e.spec = {"ghost_mass",
            true,
            "ghost density and ghost mass (paper section 3.2, Eq. 15-19)",
            "ghost_mass",
            {"thin_sheets"},
            [](const config::Table* t, const scene::ParseContext&) -> std::shared_ptr<const stage::StageParams> {
              return std::make_shared<ghost_mass::GhostMassParams>(ghost_mass::parse_ghost_mass(t));
            }};
  e.halo = [](const scene::Scene& s) {
    return ghost_mass::GhostMass::halo_cells(s.flip.sharp_radius * s.constants.d0, s.grid.dx);
  };
  e.make = [](const scene::Scene& s, stage::FluidState& st) {
    auto g = std::make_unique<ghost_mass::GhostMass>(s.flip.sharp_radius * s.constants.d0, st.dec, st.particles);
    st.transfer_mass = g->attribute();  // P2G and the sheet stage's density weigh by m_G
    if (s.params<ghost_mass::GhostMassParams>("ghost_mass").pressure) st.face_density = st.dec.make_mac(1.0);
    return g;
  };
  return e;
}

Entry volume() {
  Entry e;
  e.spec = {"volume",
            false,
            "volume correction: particles out of compressed regions and into voids (core)",
            "volume",
            {},
            [](const config::Table* t, const scene::ParseContext&) -> std::shared_ptr<const stage::StageParams> {
              return std::make_shared<pressure::VolumeParams>(pressure::parse_volume(t));
            }};
  // A particle moves by at most max_shift cells here before its advection.
  e.halo = [](const scene::Scene& s) {
    return flip::AdvectionStage::halo_cells(s.time.cfl) +
           static_cast<int>(std::ceil(s.params<pressure::VolumeParams>("volume").max_shift));
  };
  e.make = [](const scene::Scene& s, stage::FluidState& st) {
    return std::make_unique<pressure::VolumeStage>(s.params<pressure::VolumeParams>("volume"), st.dec);
  };
  return e;
}

Entry surface() {
  Entry e;
  e.spec = {"surface",
            true,
            "surface level set and mesh per written frame (paper section 4, step 7)",
            "surface",
            {},
            [](const config::Table* t, const scene::ParseContext&) -> std::shared_ptr<const stage::StageParams> {
              return std::make_shared<surface::SurfaceParams>(surface::parse_surface(t));
            }};
  e.halo = [](const scene::Scene& s) {
    return surface::halo_cells(s.params<surface::SurfaceParams>("surface"), s.constants);
  };
  e.make = [](const scene::Scene& s, stage::FluidState& st) {
    return surface::make_stage(s.params<surface::SurfaceParams>("surface"), s.constants, st.dec, st.particles);
  };
  return e;
}

std::vector<Entry> standard_entries() {
  std::vector<Entry> v;
  v.push_back(moving_solids());
  v.push_back(thin_sheets());
  v.push_back(ghost_mass());
  v.push_back(core_stage("liquid", [](const scene::Scene& s, stage::FluidState&) {
    return std::make_unique<flip::LiquidStage>(flip::distance_radii(s.flip, s.constants.d0), s.output.liquid);
  }));
  v.push_back(core_stage(
      "p2g",
      [](const scene::Scene& s, stage::FluidState& st) {
        return std::make_unique<flip::ToGridStage>(
            p2g_kernel(s), s.flip.sharp_radius,
            flip::ToGridStage::p2g_layers(p2g_kernel(s), extrapolation_layers(s, st)));
      },
      [](const scene::Scene& s) { return flip::ToGridStage::halo_cells(p2g_kernel(s), s.grid.dx); }));
  v.push_back(core_stage(
      "forces", [](const scene::Scene&, stage::FluidState&) { return std::make_unique<flip::ForcesStage>(); }));
  v.push_back(core_stage("projection", [](const scene::Scene& s, stage::FluidState& st) {
    return std::make_unique<pressure::ProjectionStage>(st.dec, extrapolation_layers(s, st), s.output.pressure,
                                                       s.output.divergence, s.separating_walls, s.separation_head);
  }));
  v.push_back(volume());
  v.push_back(core_stage("g2p", [](const scene::Scene& s, stage::FluidState&) {
    return std::make_unique<flip::ToParticlesStage>(s.flip.flip_ratio, s.flip.ratio_time);
  }));
  v.push_back(core_stage(
      "advection",
      [](const scene::Scene& s, stage::FluidState&) {
        return std::make_unique<flip::AdvectionStage>(s.time.cfl, s.time.substep_bound());
      },
      [](const scene::Scene& s) { return flip::AdvectionStage::halo_cells(s.time.cfl); }));
  v.push_back(core_stage(
      "migration", [](const scene::Scene&, stage::FluidState&) { return std::make_unique<flip::MigrationStage>(); }));
  v.push_back(surface());
  return v;
}

}  // namespace

const Registry& Registry::standard() {
  static const Registry r = [] {
    Registry reg;
    reg.entries_ = standard_entries();
    return reg;
  }();
  return r;
}

Registry Registry::with(Entry e, const std::string& after) const {
  Registry r = *this;
  auto at = std::find_if(r.entries_.begin(), r.entries_.end(), [&](const Entry& x) { return x.spec.name == after; });
  if (at == r.entries_.end()) throw std::logic_error("registry: no stage named " + after);
  r.entries_.insert(at + 1, std::move(e));
  return r;
}

std::vector<scene::StageSpec> Registry::specs() const {
  std::vector<scene::StageSpec> out;
  for (const auto& e : entries_) out.push_back(e.spec);
  return out;
}

std::vector<const Entry*> Registry::pipeline(const scene::Scene& s) const {
  std::vector<const Entry*> out;
  for (const auto& e : entries_)
    if (s.runs(e.spec)) out.push_back(&e);
  return out;
}

int Registry::halo(const scene::Scene& s) const {
  int h = 3;
  for (const Entry* e : pipeline(s))
    if (e->halo) h = std::max(h, e->halo(s));
  return h;
}

scene::Scene load_scene(const std::string& file, const std::vector<std::string>& overrides, const Registry& registry) {
  return scene::load(file, overrides, registry.specs());
}

}  // namespace ghostflip::sim
