#include "src/app/app.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "src/app/memory.hpp"
#include "src/core/error.hpp"
#include "src/core/petsc.hpp"
#include "src/gpu/gpu.hpp"
#include "src/io/checkpoint.hpp"
#include "src/io/output.hpp"
#include "src/io/view_state.hpp"
#include "src/sim/simulation.hpp"

namespace ghostflip::app {

const char* const kUsage =
    "usage: mpirun -n N ghostflip SCENE.toml [key=value ...] [PETSc options]\n"
    "       mpirun -n M ghostflip --restart CHECKPOINT.h5|FOLDER [key=value ...] [PETSc options]\n"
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
    "  --restart F      go on from checkpoint F (or the newest in folder F) on any rank count:\n"
    "                   the scene is the checkpoint's; only time.end, time.max_steps,\n"
    "                   time.substep_cfl and output.checkpoint_* may be overridden. Same\n"
    "                   rank count and keys: the same results, bit for bit, as the run\n"
    "                   that was not stopped.\n"
    "  checkpoints      output.checkpoint_every=N writes one every N frames; SIGTERM, SIGINT\n"
    "                   or SIGUSR1 finish the substep, write one and stop (exit 4)\n"
    "  PETSc options    e.g. -pressure_ksp_type cg -pressure_pc_type mfmg|gamg|hypre|mg|bjacobi|jacobi\n"
    "                   -pressure_ksp_rtol 1e-6 -pressure_ksp_monitor -log_view -options_left\n"
    "                   -pressure_theta_min 0.01 (smallest ghost-fluid surface fraction)\n"
    "  load balancing   -balance 0 keeps PETSc's even split of the box; -balance_threshold 1.1\n"
    "                   (max/mean of particles or liquid cells over the ranks that asks for a new\n"
    "                   split), -balance_cell_weight 3 -balance_box_weight 0.15 (work per liquid\n"
    "                   and per box cell, in particles); see docs/scaling.md\n"
    "  halo exchanges   -halo_overlap 0 completes every exchange before the work that follows\n"
    "                   (the default overlaps them where a kernel has work without ghosts)\n"
    "  GPU              -use_gpu 1 asks for the CUDA path: it says whether a device is there;\n"
    "                   the stages still run on the CPU (docs/gpu.md)\n"
    "\n"
    "Exit status: 0 done, 2 bad scene, checkpoint or arguments (nothing written), 3 pressure\n"
    "solve diverged or a substep not computable (frames written so far are intact), 4 stopped\n"
    "by a signal after writing a checkpoint, 1 any other error.\n";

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
    if (s == "--restart" || s.rfind("--restart=", 0) == 0) {
      if (s == "--restart" && (i + 1 >= argc || argv[i + 1][0] == '\0')) {
        if (a.error.empty()) a.error = "--restart needs a checkpoint file or an output folder";
        continue;
      }
      a.restart = s == "--restart" ? argv[++i] : s.substr(10);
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
  if (!a.restart.empty() && !a.scene.empty() && a.error.empty())
    a.error = std::string("a restart takes its scene from the checkpoint: give --restart ")
                  .append(a.restart)
                  .append(" without '")
                  .append(a.scene)
                  .append("' (overrides key=value may follow)");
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
  char substep[64] = "";
  if (scene.time.substep_bound() > scene.time.cfl)
    std::snprintf(substep, sizeof substep, " (the fastest particle %.3g)", scene.time.substep_bound());
  std::printf(
      "ghostflip: scene %s (%s)\n  grid %dx%dx%d, dx %.5g m, %d ranks as %dx%dx%d, halo %d\n"
      "  %lld particles, mass %.6g kg, end %.4g s at %.4g fps, cfl %.3g%s, max_dt %.4g s\n"
      "  pipeline: seed -> %s\n  output: %s\n",
      scene.name.c_str(), scene.file.c_str(), g.cells[0], g.cells[1], g.cells[2], g.dx, dec.size(), pg[0], pg[1], pg[2],
      dec.halo(), st.particles, st.total_mass, scene.time.end, scene.time.fps, scene.time.cfl, substep,
      scene.time.max_dt, pipeline.c_str(), scene.output.folder.c_str());
  std::fflush(stdout);
}
}  // namespace

namespace {

// The signal that asked the run to stop (0: none). A second one of any of
// them stops the process at once (the default action), for a user who does
// not want to wait for the checkpoint.
volatile std::sig_atomic_t g_stop_signal = 0;
extern "C" void on_stop_signal(int sig) {
  if (g_stop_signal != 0) {
    std::signal(sig, SIG_DFL);
    std::raise(sig);
    return;
  }
  g_stop_signal = sig;
  // mpirun, given SIGTERM or SIGINT, passes it on and stops reading the
  // ranks' output: a progress line would then end the rank by SIGPIPE
  // before its checkpoint is written (seen under Open MPI 4.1).
  std::signal(SIGPIPE, SIG_IGN);
}
const char* signal_name(int sig) {
  return sig == SIGTERM ? "SIGTERM" : sig == SIGINT ? "SIGINT" : sig == SIGUSR1 ? "SIGUSR1" : "a signal";
}

/// The keys a restart may change: when to stop and when to checkpoint, and
/// time.substep_cfl (the fastest particle's bound, which the state does not
/// depend on: a run stopped by "lower time.substep_cfl" goes on from its
/// last checkpoint with a lower one). Everything else shapes the state the
/// checkpoint holds.
void check_restart_overrides(const std::string& file, const std::vector<std::string>& overrides) {
  for (const std::string& o : overrides) {
    const std::string key = o.substr(0, o.find('='));
    if (key == "time.end" || key == "time.max_steps" || key == "time.substep_cfl" ||
        key.rfind("output.checkpoint_", 0) == 0)
      continue;
    throw core::InputError(file + ": key '" + key +
                           "' cannot change on a restart (the checkpoint's state was computed with the scene it "
                           "stores); a restart may override time.end, time.max_steps, time.substep_cfl and "
                           "output.checkpoint_*");
  }
}

/// The scene of a run: the file's, or the checkpoint's (its stored text and
/// overrides, then the restart's, writing into the checkpoint's folder).
scene::Scene load(const Args& args, const io::CheckpointHeader* resume, const sim::Registry& registry) {
  if (!resume) return sim::load_scene(args.scene, args.overrides, registry);
  check_restart_overrides(resume->path, args.overrides);
  std::vector<std::string> overrides = resume->overrides;
  overrides.insert(overrides.end(), args.overrides.begin(), args.overrides.end());
  std::string label = resume->scene_file;
  label.append(" (as stored in ").append(resume->path).append(")");
  scene::Scene s = scene::load_text(label, resume->scene_text, overrides, registry.specs());
  s.file = resume->scene_file;
  s.output.folder = std::filesystem::absolute(resume->path).parent_path().string();
  return s;
}

}  // namespace

void run(const Args& args, const decomposition::Runtime& runtime) {
  const int rank = runtime.rank();
  const sim::Registry& registry = sim::Registry::standard();
  std::unique_ptr<io::CheckpointHeader> resume;
  if (!args.restart.empty()) resume = std::make_unique<io::CheckpointHeader>(io::read_checkpoint_header(args.restart));
  const scene::Scene scene = load(args, resume.get(), registry);
  decomposition::Decomposition::check_indices(scene.grid);
  {
    std::string source;
    const double mine = memory_limit_per_rank(runtime.node_ranks(), source);
    const double least = -runtime.max(-mine);
    if (least < mine) source = "the memory of another node";
    check_memory(scene, runtime.size(), least, source);
  }
  const decomposition::BalanceOptions balance = decomposition::BalanceOptions::from_options();
  // The split the run starts on: PETSc's even split of the box. The output
  // keeps it for its communicator (its writers use nothing else), and a
  // rebalance replaces `dec` and the simulation built on it.
  const decomposition::Decomposition initial(scene.grid, registry.halo(scene));
  std::unique_ptr<decomposition::Decomposition> balanced;
  const decomposition::Decomposition* dec = &initial;
  // A restart on the rank count that wrote the checkpoint goes on with its
  // split (its particles are those ranks', and the bits depend on it).
  if (resume && resume->ranks == runtime.size() && !resume->split[0].empty()) {
    balanced = std::make_unique<decomposition::Decomposition>(scene.grid, registry.halo(scene), resume->split);
    dec = balanced.get();
  }
  auto sim = std::make_unique<sim::Simulation>(scene, *dec, registry,
                                               resume ? sim::Simulation::Start::Restore : sim::Simulation::Start::Seed);
  if (resume) io::read_checkpoint(*resume, *sim);
  const sim::StepStats st = sim->stats();
  if (st.particles == 0 && !resume)
    throw core::InputError(scene.file +
                           ": key 'fluid': the fluid regions contain no particle (zero liquid cells); "
                           "expected blocks or spheres larger than a cell and outside the solids");
  // -use_gpu: the CUDA path (docs/gpu.md). Its kernels are checked against
  // the CPU references by tests/gpu/gpu_kernels, but no stage calls them
  // yet: every run takes the CPU path, and one that asks says why, once.
  const bool use_gpu = core::option_bool(nullptr, "-use_gpu", false);
  if (rank == 0) {
    print_start(scene, *dec, st, sim->pipeline());
    if (use_gpu) {
      const gpu::DeviceInfo d = gpu::probe();
      if (d.present)
        std::printf(
            "  gpu: %s found, but the stages do not run on the CUDA kernels yet (docs/gpu.md): the CPU path "
            "runs\n",
            d.name.c_str());
      else
        std::printf("  gpu: %s: the CPU path runs\n", d.why.c_str());
    }
    if (resume) {
      std::printf("  restart: from %s (frame %d + %lld substeps, t = %.6g s, %lld substeps, written by %d ranks)\n",
                  resume->path.c_str(), resume->frame, resume->frame_substeps, resume->time, resume->steps,
                  resume->ranks);
      if (resume->pipeline != sim->pipeline())
        std::printf("  warning: the checkpoint's pipeline was: %s\n", resume->pipeline.c_str());
      // PETSc options are the command line's, not the checkpoint's: other
      // solver settings give other bits (and may be meant to).
      if (resume->petsc_options != decomposition::Runtime::options())
        std::printf("  note: the run that wrote the checkpoint had the PETSc options '%s', this one '%s'\n",
                    resume->petsc_options.c_str(), decomposition::Runtime::options().c_str());
      std::fflush(stdout);
    }
  }
  io::Output out(scene, initial, *sim, resume.get());
  out.set_petsc_options(decomposition::Runtime::options());
  const scene::TimeParams& time = scene.time;
  const int frames =
      static_cast<int>(std::clamp(std::ceil(time.end * time.fps - 1e-9), 1.0, double(scene::kMaxFrames)));
  const int first = resume ? resume->frame + 1 : 1;
  if (resume && first > frames && rank == 0)
    std::printf("  nothing left to run: the checkpoint is at frame %d of %d (raise time.end to go on)\n", resume->frame,
                frames);
  const auto t_start = std::chrono::steady_clock::now();
  auto seconds_since = [](auto t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  // A stop asked for by a signal: every rank agrees on it after a substep
  // (one reduction), writes the checkpoint and stops with exit 4.
  g_stop_signal = 0;
  for (int sig : {SIGTERM, SIGINT, SIGUSR1}) std::signal(sig, on_stop_signal);
  auto stop_if_asked = [&](int frame_done, long long substeps) {
    const int sig = static_cast<int>(dec->max(static_cast<long long>(g_stop_signal)));
    if (sig == 0) return;
    const std::string path = out.checkpoint(*sim, frame_done, substeps);
    char b[160];
    std::snprintf(b, sizeof b,
                  "stopped by %s at t = %.6g s (frame %d + %lld substeps); checkpoint written: ", signal_name(sig),
                  sim->time(), frame_done, substeps);
    std::string message = b;
    message.append(path).append("\n  go on with: mpirun -n N ghostflip --restart ").append(path);
    throw core::Interrupted(message);
  };
  // A new split where the work is uneven over the ranks (max / mean past
  // -balance_threshold) and the new one is clearly better: at start and
  // after every frame.
  auto rebalance = [&](const std::string& when) {
    if (!balance.enabled || dec->size() == 1) return;
    const decomposition::Imbalance now = sim->imbalance();
    if (now.worst() <= balance.threshold) return;
    const decomposition::Split split = decomposition::balanced_split(*dec, sim->particles(), sim->state().phi, balance);
    if (split.predicted.worst() > 0.95 * now.worst()) return;
    auto next = std::make_unique<decomposition::Decomposition>(scene.grid, registry.halo(scene), split.ranges);
    const auto t0 = std::chrono::steady_clock::now();
    sim = sim::Simulation::moved(std::move(sim), *next, registry);
    balanced = std::move(next);  // the split before is no longer needed
    dec = balanced.get();
    const decomposition::Imbalance after = sim->imbalance();
    if (rank == 0) {
      std::printf(
          "  rebalanced %s, t = %.4g s: %s; particles max/mean %.3f -> %.3f, liquid cells %.3f -> %.3f (%.2f s)\n",
          when.c_str(), sim->time(), split.describe().c_str(), now.particles, after.particles, now.liquid_cells,
          after.liquid_cells, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      std::fflush(stdout);
    }
  };
  // (Not on a restart from a checkpoint written mid-frame: the run that wrote
  // it would have gone on to the frame's end first, with its split.)
  if (!resume || resume->frame_substeps == 0) rebalance("at start");
  if (!resume) out.frame(*sim, 0, frames, 0, 0.0, 0.0);
  double pss_peak = proportional_bytes();  // see the run's last lines
  // The newest frame written (the last line names the frames).
  int last_frame = resume ? resume->frame : 0;
  for (int frame = first; frame <= frames; ++frame) {
    const auto f_start = std::chrono::steady_clock::now();
    const double t_end = std::min(time.end, frame / time.fps);
    // A checkpoint written mid-frame (by a signal) goes on with that frame.
    long long substeps = resume && frame == first ? resume->frame_substeps : 0;
    while (sim->time() < t_end - 1e-12 * std::max(1.0, t_end)) {
      if (time.max_steps > 0 && sim->steps() >= time.max_steps) break;
      // Equal substeps up to the frame time, none much shorter than the others.
      const double left = t_end - sim->time();
      const double dt = sim->stable_dt();
      // A speed the CFL bound cannot use (inf, NaN) gives no step at all.
      if (!(dt > 0) || !std::isfinite(dt))
        throw core::Unstable("no usable time step at t = " + std::to_string(sim->time()) + " s (stable dt " +
                             std::to_string(dt) + " s): a speed is not finite");
      const double n = std::ceil(left / dt - 1e-9);
      sim->step(left / n, scene.output.frames && n <= 1);  // the last substep of a written frame
      ++substeps;
      if (sim->time() < t_end - 1e-12 * std::max(1.0, t_end)) stop_if_asked(frame - 1, substeps);
    }
    out.frame(*sim, frame, frames, substeps, seconds_since(f_start), seconds_since(t_start));
    last_frame = frame;
    pss_peak = std::max(pss_peak, proportional_bytes());
    const bool last = frame == frames || (time.max_steps > 0 && sim->steps() >= time.max_steps);
    if (scene.output.checkpoint_every > 0 && (frame % scene.output.checkpoint_every == 0 || last)) {
      const std::string path = out.checkpoint(*sim, frame, 0);
      if (rank == 0) std::printf("  checkpoint %s\n", path.c_str());
    }
    if (!last) stop_if_asked(frame, 0);
    if (time.max_steps > 0 && sim->steps() >= time.max_steps) break;
    if (!last) rebalance("after frame " + std::to_string(frame));
  }
  for (int sig : {SIGTERM, SIGINT, SIGUSR1}) std::signal(sig, SIG_DFL);
  // What the whole job held at its peak (each rank's peak, summed: they
  // need not coincide, so this bounds the job's peak from above).
  const double peak = peak_resident_bytes(), all = runtime.sum(peak), largest = runtime.max(peak);
  // The same with the pages the ranks share (the libraries' code) counted
  // once, as the machine holds them; sampled at the frames' ends (the kernel
  // keeps no peak of it), so it can miss a peak inside a frame.
  const double pss_all = runtime.sum(std::max(pss_peak, proportional_bytes()));
  if (rank == 0) {
    std::printf("  peak memory: %.1f MiB over %d ranks (largest rank %.1f MiB); wall %.2f s\n", all / (1 << 20),
                runtime.size(), largest / (1 << 20), seconds_since(t_start));
    std::printf(
        "  shared pages counted once: %.1f MiB over %d ranks (the largest proportional set size at a frame's "
        "end, summed)\n",
        pss_all / (1 << 20), runtime.size());
  }
  // What the ranks sent each other per substep of this run (scaling studies
  // read this line; docs/scaling.md).
  const long long run_steps = sim->steps() - (resume ? resume->steps : 0);
  if (runtime.size() > 1 && run_steps > 0) {
    const decomposition::Traffic t = decomposition::traffic();
    const double per = 1.0 / static_cast<double>(run_steps);
    const double bytes = runtime.sum(static_cast<double>(t.bytes) * per) / runtime.size();
    const double most = runtime.max(static_cast<double>(t.bytes) * per);
    const double messages = runtime.sum(static_cast<double>(t.messages) * per) / runtime.size();
    const double reductions = runtime.max(static_cast<double>(t.reductions) * per);
    const double rounds = runtime.max(static_cast<double>(t.rounds) * per);
    const double face_rounds = runtime.max(static_cast<double>(t.face_rounds) * per);
    if (rank == 0)
      std::printf(
          "  traffic per rank and substep: %.4g MB in %.4g messages, %.4g reductions (mean over ranks; "
          "largest rank %.4g MB); %.4g rounds to all neighbours, %.4g to the face neighbours\n",
          bytes / 1e6, messages, reductions, most / 1e6, rounds, face_rounds);
  }
  // The run's last line: where its output is and the command that shows it.
  if (rank == 0) {
    const std::string& folder = scene.output.folder;
    const std::string abs = std::filesystem::absolute(folder).lexically_normal().string();
    if (scene.output.frames)
      std::printf("  output: %s (frames 0-%d, stats.csv); see it: scripts/view %s  (or: paraview --state %s/%s)\n",
                  abs.c_str(), last_frame, folder.c_str(), abs.c_str(), io::view_state_name(scene.name).c_str());
    else
      std::printf("  output: %s (stats.csv; no frames: output.frames = false)\n", abs.c_str());
    std::fflush(stdout);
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
