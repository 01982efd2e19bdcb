// ghostflip: MPI-distributed FLIP water simulator.
//   mpirun -n N ghostflip SCENE.toml [key=value ...] [PETSc options]
#include <petscsys.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "decomposition/decomposition.hpp"
#include "src/io/frame_writer.hpp"
#include "src/io/surface_writer.hpp"
#include "src/scene/scene.hpp"
#include "src/sim/simulation.hpp"

using namespace ghostflip;

namespace {

const char* kUsage =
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

struct Args {
  std::string scene, error;
  std::vector<std::string> overrides;
  std::vector<char*> petsc;  // argv[0] + PETSc options
  bool help = false, help_scene = false;
};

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

std::string format_seconds(double s) {
  char b[32];
  if (s < 120)
    std::snprintf(b, sizeof b, "%.0fs", s);
  else
    std::snprintf(b, sizeof b, "%dm%02ds", int(s) / 60, int(s) % 60);
  return b;
}

int run(const Args& args, int rank) {
  Scene scene = load_scene(args.scene, args.overrides);
  const GridGeometry& g = scene.grid;
  const int halo = required_halo(scene);
  Decomposition dec(PETSC_COMM_WORLD, g, halo);
  Simulation sim(scene, dec);
  StepStats st = sim.stats();
  if (st.particles == 0)
    throw SceneError(scene.file +
                     ": key 'fluid': the fluid regions contain no particle (zero liquid cells); "
                     "expected blocks or spheres larger than a cell and outside the solids");
  const std::string pipeline = sim.pipeline();
  const std::vector<std::string> stat_names = sim.stage_stat_names();
  if (rank == 0) {
    const Index3& pg = dec.process_grid();
    std::printf(
        "ghostflip: scene %s (%s)\n  grid %dx%dx%d, dx %.5g m, %d ranks as %dx%dx%d, halo %d\n"
        "  %lld particles, mass %.6g kg, end %.4g s at %.4g fps, cfl %.3g, max_dt %.4g s\n"
        "  pipeline: seed -> %s\n",
        scene.name.c_str(), scene.file.c_str(), g.cells[0], g.cells[1], g.cells[2], g.dx, dec.size(), pg[0], pg[1],
        pg[2], halo, st.particles, st.total_mass, scene.end_time, scene.fps, scene.cfl, scene.max_dt, pipeline.c_str());
    std::printf("  output: %s\n", scene.output_folder.c_str());
    std::fflush(stdout);
  }
  std::unique_ptr<FrameWriter> writer = std::make_unique<FrameWriter>(scene, dec, stat_names, pipeline);

  const int frames = std::max(1, static_cast<int>(std::ceil(scene.end_time * scene.fps - 1e-9)));
  const auto t_start = std::chrono::steady_clock::now();
  auto row = [&](int frame, double t, long long substeps, double its, double wall, const StepStats& s,
                 const std::vector<double>& extra) {
    char b[512];
    std::snprintf(b, sizeof b, "%d,%.9g,%lld,%lld,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.4g,%.4g", frame, t, substeps,
                  s.particles, s.total_mass, s.kinetic_energy, s.com.x, s.com.y, s.com.z, s.max_speed, its, wall);
    std::string r = b;
    for (double v : extra) {
      std::snprintf(b, sizeof b, ",%.17g", v);
      r += b;
    }
    return r;
  };
  std::unique_ptr<SurfaceWriter> surface_writer;
  if (sim.surface() && scene.write_frames) surface_writer = std::make_unique<SurfaceWriter>(scene, dec, pipeline);
  // A written frame: the surface first (its level set may go into the HDF5 file).
  auto write_frame = [&](int frame, double t) {
    if (!scene.write_frames) return;
    sim.reconstruct_surface();
    writer->write(sim, frame, t);
    if (surface_writer) surface_writer->write(*sim.surface(), frame, t);
  };
  auto column = [&](const char* name) -> long {
    const auto at = std::find(stat_names.begin(), stat_names.end(), name);
    return at == stat_names.end() ? -1 : static_cast<long>(at - stat_names.begin());
  };
  const long c_thin = column("thin"), c_tris = column("surface_triangles");
  write_frame(0, 0.0);
  writer->append_stats(row(0, 0.0, 0, 0, 0, st, sim.take_stage_stats()));

  double t = 0;
  for (int frame = 1; frame <= frames; ++frame) {
    const auto f_start = std::chrono::steady_clock::now();
    const double t_end = std::min(scene.end_time, frame / scene.fps);
    long long substeps = 0, its = 0;
    while (t < t_end - 1e-12 * std::max(1.0, t_end)) {
      if (scene.max_steps > 0 && sim.steps() >= scene.max_steps) break;
      double dt = sim.stable_dt();
      // Equal substeps up to the frame time, none much shorter than the others.
      const double left = t_end - t;
      const double n = std::ceil(left / dt - 1e-9);
      dt = left / n;
      sim.step(dt, scene.write_frames && n <= 1);  // the last substep of a written frame
      t += dt;
      ++substeps;
      its += sim.last_projection().iterations;
    }
    st = sim.stats();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - f_start).count();
    const double mean_its = substeps ? double(its) / substeps : 0.0;
    write_frame(frame, t);
    const std::vector<double> extra = sim.take_stage_stats();
    writer->append_stats(row(frame, t, substeps, mean_its, wall, st, extra));
    if (rank == 0) {
      const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
      const double eta = elapsed / frame * (frames - frame);
      std::printf(
          "frame %4d/%d  t=%.4f  substeps=%lld  particles=%lld  mass=%.9g  KE=%.5g  com=(%.4f,%.4f,%.4f)  "
          "max_speed=%.4g  its/solve=%.1f  wall=%.2fs  ETA %s\n",
          frame, frames, t, substeps, st.particles, st.total_mass, st.kinetic_energy, st.com.x, st.com.y, st.com.z,
          st.max_speed, mean_its, wall, format_seconds(eta).c_str());
      if (c_thin >= 0) {
        const double* e = extra.data() + c_thin;
        std::printf("           sheets: thin=%.0f inserted=%.0f removed=%.0f%s\n", e[0], e[1], e[2],
                    e[3] > 0 ? "  (particle budget sheets.max_particles reached: insertion limited)" : "");
      }
      if (c_tris >= 0 && surface_writer) {
        const double* e = extra.data() + c_tris;
        std::printf("           surface: triangles=%.0f area=%.5g m^2 volume=%.5g m^3\n", e[0], e[1], e[2]);
      }
      std::fflush(stdout);
    }
    if (scene.max_steps > 0 && sim.steps() >= scene.max_steps) break;
  }
  return 0;
}

}  // namespace

/// Before MPI is initialised (help, argument errors): whether this process is
/// the first rank under mpirun (Open MPI's variable), so one copy is printed.
static bool first_process() {
  const char* r = std::getenv("OMPI_COMM_WORLD_RANK");
  return !r || std::strcmp(r, "0") == 0;
}

int main(int argc, char** argv) {
  Args args = split_args(argc, argv);
  if (args.help || args.help_scene || args.scene.empty()) {
    if (first_process()) {
      if (args.help_scene)
        std::cout << scene_keys_help();
      else
        std::cout << kUsage;
    }
    if (args.scene.empty() && !args.help && !args.help_scene) {
      if (first_process()) std::cerr << "ghostflip: error: no scene file given\n";
      return 2;
    }
    return 0;
  }
  if (!args.error.empty()) {
    if (first_process()) std::cerr << "ghostflip: error: " << args.error << "\n";
    return 2;
  }
  int pargc = static_cast<int>(args.petsc.size()) - 1;
  char** pargv = args.petsc.data();
  if (PetscInitialize(&pargc, &pargv, nullptr, nullptr) != 0) return 1;
  int rank = 0;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  int status = 0;
  try {
    status = run(args, rank);
  } catch (const SceneError& e) {
    if (rank == 0) std::cerr << "ghostflip: error: " << e.what() << "\n";
    status = 2;
  } catch (const SolverDiverged& e) {
    if (rank == 0) std::cerr << "ghostflip: error: " << e.what() << " (reason " << e.reason << ")\n";
    status = 3;
  } catch (const std::exception& e) {
    std::cerr << "ghostflip: error on rank " << rank << ": " << e.what() << "\n";
    MPI_Abort(PETSC_COMM_WORLD, 1);
  }
  PetscFinalize();
  return status;
}
