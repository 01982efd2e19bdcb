// ghostflip: MPI-distributed FLIP water simulator.
//   mpirun -n N ghostflip SCENE.toml [key=value ...] [PETSc options]
//   mpirun -n M ghostflip --restart CHECKPOINT|FOLDER [key=value ...] [PETSc options]
// The arguments, the parallel runtime and the exit status; the run itself is
// app::run (src/app/app.hpp).
#include <iostream>

#include "decomposition/runtime.hpp"
#include "src/app/app.hpp"
#include "src/core/error.hpp"

using namespace ghostflip;

int main(int argc, char** argv) {
  app::Args args = app::split_args(argc, argv);
  const bool first = decomposition::Runtime::first_process();
  if (args.help || args.help_scene) {
    if (first) std::cout << (args.help_scene ? app::scene_help() : std::string(app::kUsage));
    return 0;
  }
  if (args.error.empty() && args.scene.empty() && args.restart.empty()) {
    if (first) std::cout << app::kUsage;
    if (first) std::cerr << "ghostflip: error: no scene file given\n";
    return 2;
  }
  if (!args.error.empty()) {
    if (first) std::cerr << "ghostflip: error: " << args.error << "\n";
    return 2;
  }
  int pargc = static_cast<int>(args.petsc.size()) - 1;
  char** pargv = args.petsc.data();
  decomposition::Runtime runtime(pargc, pargv);
  try {
    app::run(args, runtime);
  } catch (const core::InputError& e) {
    if (runtime.rank() == 0) std::cerr << "ghostflip: error: " << e.what() << "\n";
    return 2;
  } catch (const core::SolverDiverged& e) {
    if (runtime.rank() == 0) std::cerr << "ghostflip: error: " << e.what() << " (reason " << e.reason << ")\n";
    return 3;
  } catch (const core::Unstable& e) {
    if (runtime.rank() == 0) std::cerr << "ghostflip: error: " << e.what() << "\n";
    return 3;
  } catch (const core::Interrupted& e) {
    if (runtime.rank() == 0) std::cerr << "ghostflip: " << e.what() << "\n";
    return 4;
  } catch (const std::exception& e) {
    std::cerr << "ghostflip: error on rank " << runtime.rank() << ": " << e.what() << "\n";
    decomposition::Runtime::abort(1);
  }
  return 0;
}
