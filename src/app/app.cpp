#include "src/app/app.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "src/app/memory.hpp"
#include "src/core/error.hpp"
#include "src/io/output.hpp"
#include "src/sim/simulation.hpp"

namespace ghostflip::app {

const char* const kUsage =
    "usage: mpirun -n N ghostflip SCENE.toml [key=value ...] [PETSc options]\n"
    "\n"
    "Runs the FLIP simulation of SCENE.toml and writes frames (HDF5 + XDMF for ParaView),\n"
    "with effect \"surface\" the liquid's surface meshes (surface.pvd, VTK), and stats.csv\n"
    "to the scene's output folder (default out/<name>). The scene's effects pick the stages:\n"
    "effects=[\"thin_sheets\",\"ghost_mass\",\"moving_solids\",\"surface\"] (see --help-scene).\n"
    "\n"
    "  key=value        override a scene key by its dotted path, e.g. time.end=0.5\n"
    "                   domain.cells=[64,64,64] flip.kernel=sharp (values are TOML;\n"
    "                   a bare word is a string). Put them before the PETSc options.\n"
    "  --help, -h       this text;  --help-scene  every scene key\n"
    "  PETSc options    e.g. -pressure_ksp_type cg -pressure_pc_type gamg|hypre|mg|bjacobi|jacobi\n"
    "                   -pressure_ksp_rtol 1e-6 -pressure_ksp_monitor -log_view -options_left\n"
    "                   -pressure_theta_min 0.01 (smallest ghost-fluid surface fraction)\n"
    "\n"
    "Exit status: 0 done, 2 bad scene or arguments (nothing written), 3 pressure solve\n"
    "diverged (frames written so far are intact), 1 any other error.\n";

Args split_args(int argc, char** argv) {
  Args a;
  a.petsc.push_back(argv[0]);
  bool petsc_started = false;
  for (int i = 1; i < argc; ++i) {
    const std::string s = argv[i];
    if (s == "--help" || s == "-h") {
      a.help = true;
      continue;
    }
    if (s == "--help-scene") {
      a.help_scene = true;
      continue;
    }
    if (!s.empty() && s[0] == '-') petsc_started = true;
    if (s[0] != '-' && s.find('=') != std::string::npos) {
      a.overrides.push_back(s);
      continue;
    }
    if (!petsc_started && a.scene.empty()) {
      a.scene = s;
      continue;
    }
    if (!petsc_started && a.error.empty())
      a.error = "unexpected argument '" + s + "': expected key=value (scene overrides) or PETSc options (-name value)";
    a.petsc.push_back(argv[i]);
  }
  a.petsc.push_back(nullptr);
  return a;
}

std::string scene_help() {
  return scene::keys_help(sim::Registry::standard().specs());
}

namespace {
void print_start(const scene::Scene& scene, const decomposition::Decomposition& dec, const sim::StepStats& st,
                 const std::string& pipeline) {
  const grid::GridGeometry& g = scene.grid;
  const core::Index3& pg = dec.process_grid();
  std::printf(
      "ghostflip: scene %s (%s)\n  grid %dx%dx%d, dx %.5g m, %d ranks as %dx%dx%d, halo %d\n"
      "  %lld particles, mass %.6g kg, end %.4g s at %.4g fps, cfl %.3g, max_dt %.4g s\n"
      "  pipeline: seed -> %s\n  output: %s\n",
      scene.name.c_str(), scene.file.c_str(), g.cells[0], g.cells[1], g.cells[2], g.dx, dec.size(), pg[0], pg[1], pg[2],
      dec.halo(), st.particles, st.total_mass, scene.time.end, scene.time.fps, scene.time.cfl, scene.time.max_dt,
      pipeline.c_str(), scene.output.folder.c_str());
  std::fflush(stdout);
}
}  // namespace

void run(const Args& args, const decomposition::Runtime& runtime) {
  const int rank = runtime.rank();
  const sim::Registry& registry = sim::Registry::standard();
  const scene::Scene scene = sim::load_scene(args.scene, args.overrides, registry);
  decomposition::Decomposition::check_indices(scene.grid);
  {
    std::string source;
    const double mine = memory_limit_per_rank(runtime.node_ranks(), source);
    const double least = -runtime.max(-mine);
    if (least < mine) source = "the memory of another node";
    check_memory(scene, runtime.size(), least, source);
  }
  const decomposition::Decomposition dec(scene.grid, registry.halo(scene));
  sim::Simulation sim(scene, dec, registry);
  const sim::StepStats st = sim.stats();
  if (st.particles == 0)
    throw core::InputError(scene.file +
                           ": key 'fluid': the fluid regions contain no particle (zero liquid cells); "
                           "expected blocks or spheres larger than a cell and outside the solids");
  if (rank == 0) print_start(scene, dec, st, sim.pipeline());
  io::Output out(scene, dec, sim);
  const scene::TimeParams& time = scene.time;
  const int frames =
      static_cast<int>(std::clamp(std::ceil(time.end * time.fps - 1e-9), 1.0, double(scene::kMaxFrames)));
  const auto t_start = std::chrono::steady_clock::now();
  auto seconds_since = [](auto t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  out.frame(sim, 0, frames, 0, 0.0, 0.0);
  for (int frame = 1; frame <= frames; ++frame) {
    const auto f_start = std::chrono::steady_clock::now();
    const double t_end = std::min(time.end, frame / time.fps);
    long long substeps = 0;
    while (sim.time() < t_end - 1e-12 * std::max(1.0, t_end)) {
      if (time.max_steps > 0 && sim.steps() >= time.max_steps) break;
      // Equal substeps up to the frame time, none much shorter than the others.
      const double left = t_end - sim.time();
      const double dt = sim.stable_dt();
      // A speed the CFL bound cannot use (inf, NaN) gives no step at all.
      if (!(dt > 0) || !std::isfinite(dt))
        throw core::Unstable("no usable time step at t = " + std::to_string(sim.time()) + " s (stable dt " +
                             std::to_string(dt) + " s): a speed is not finite");
      const double n = std::ceil(left / dt - 1e-9);
      sim.step(left / n, scene.output.frames && n <= 1);  // the last substep of a written frame
      ++substeps;
    }
    out.frame(sim, frame, frames, substeps, seconds_since(f_start), seconds_since(t_start));
    if (time.max_steps > 0 && sim.steps() >= time.max_steps) break;
  }
  // What PETSc users expect of -options_left: name the options nothing read.
  if (rank == 0) {
    std::string left;
    for (const std::string& o : decomposition::Runtime::unused_options()) left += " " + o;
    if (!left.empty())
      std::fprintf(
          stderr, "ghostflip: warning: PETSc options never used (misspelt, or for a solver this run did not need):%s\n",
          left.c_str());
  }
}

}  // namespace ghostflip::app
