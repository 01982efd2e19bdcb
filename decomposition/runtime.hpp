#pragma once
// The parallel runtime of a process: PETSc (and MPI) initialised for its
// lifetime, the world rank, and the one way to stop every rank at once.
#include <string>
#include <vector>

namespace ghostflip::decomposition {

class Runtime {
 public:
  /// Collective: initialises PETSc with these arguments (PETSc options);
  /// throws std::runtime_error when it cannot.
  Runtime(int& argc, char**& argv);
  /// Collective: finalises PETSc.
  ~Runtime();
  Runtime(const Runtime&) = delete;
  Runtime& operator=(const Runtime&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }
  /// Ranks on this rank's node (shared memory), and the most on any node.
  int node_ranks() const { return node_ranks_; }
  int max_node_ranks() const { return max_node_ranks_; }
  /// The largest of v over all ranks. Collective.
  double max(double v) const;
  /// The sum of v over all ranks. Collective.
  double sum(double v) const;
  /// Rank 0's text on every rank. Collective.
  std::string broadcast(const std::string& text) const;
  /// The PETSc options given that nothing read ("-name value"): typos, as
  /// PETSc's -options_left reports them. Not collective.
  static std::vector<std::string> unused_options();
  /// Every PETSc option given, as one line ("-name value ..."). Not collective.
  static std::string options();
  /// Stops every rank with this status (MPI_Abort): for a failure on one
  /// rank that the others cannot know of.
  [[noreturn]] static void abort(int status);
  /// Before initialisation (help, argument errors): whether this process is
  /// the first rank under mpirun, so that one copy of a message is printed.
  static bool first_process();

 private:
  int rank_ = 0, size_ = 1, node_ranks_ = 1, max_node_ranks_ = 1;
};

}  // namespace ghostflip::decomposition
