#pragma once
// The failures a run reports by its exit status (docs/scenes.md): bad
// input (2), a solve that did not converge or a substep that cannot be
// computed (3), and a stop by a signal after a checkpoint (4). Every other
// exception is a bug or a system failure (1).
#include <stdexcept>
#include <string>

namespace ghostflip::core {

/// Bad input - a scene file, an override or an option: the message names the
/// file (or option), the key and what is expected. Exit status 2, and nothing
/// is written.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A linear solve that did not converge: the run stops with exit status 3;
/// the frames written so far are intact.
class SolverDiverged : public std::runtime_error {
 public:
  SolverDiverged(const std::string& what, int its, int why) : std::runtime_error(what), iterations(its), reason(why) {}
  int iterations, reason;
};

/// A substep that cannot be computed as asked (a particle would move beyond
/// the ghost cells): the run stops with exit status 3, frames intact. Thrown
/// on every rank alike.
class Unstable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// SIGTERM, SIGINT or SIGUSR1 arrived: the substep in progress finished, a
/// checkpoint was written (the message names it and the command that goes
/// on from it). Exit status 4. Thrown on every rank alike.
class Interrupted : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace ghostflip::core
