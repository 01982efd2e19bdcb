#include "decomposition/runtime.hpp"

#include <petscsys.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

namespace ghostflip::decomposition {

Runtime::Runtime(int& argc, char**& argv) {
  if (PetscInitialize(&argc, &argv, nullptr, nullptr) != 0) throw std::runtime_error("PetscInitialize failed");
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank_);
  MPI_Comm_size(PETSC_COMM_WORLD, &size_);
  MPI_Comm node;
  MPI_Comm_split_type(PETSC_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &node);
  MPI_Comm_size(node, &node_ranks_);
  MPI_Comm_free(&node);
  MPI_Allreduce(&node_ranks_, &max_node_ranks_, 1, MPI_INT, MPI_MAX, PETSC_COMM_WORLD);
}

std::vector<std::string> Runtime::unused_options() {
  std::vector<std::string> out;
  PetscInt n = 0;
  char **names = nullptr, **values = nullptr;
  if (PetscOptionsLeftGet(nullptr, &n, &names, &values) != 0) return out;
  for (PetscInt k = 0; k < n; ++k) {
    std::string o = "-";
    o.append(names[k]);
    if (values[k]) o.append(" ").append(values[k]);
    out.push_back(o);
  }
  PetscOptionsLeftRestore(nullptr, &n, &names, &values);
  return out;
}

std::string Runtime::options() {
  char* all = nullptr;
  if (PetscOptionsGetAll(nullptr, &all) != 0 || !all) return {};
  std::string out = all;
  PetscFree(all);
  return out;
}

double Runtime::max(double v) const {
  double out = v;
  MPI_Allreduce(&v, &out, 1, MPI_DOUBLE, MPI_MAX, PETSC_COMM_WORLD);
  return out;
}

double Runtime::sum(double v) const {
  double out = v;
  MPI_Allreduce(&v, &out, 1, MPI_DOUBLE, MPI_SUM, PETSC_COMM_WORLD);
  return out;
}

std::string Runtime::broadcast(const std::string& text) const {
  long long n = static_cast<long long>(text.size());
  MPI_Bcast(&n, 1, MPI_LONG_LONG, 0, PETSC_COMM_WORLD);
  std::string out = rank_ == 0 ? text : std::string(static_cast<size_t>(n), '\0');
  // In pieces of at most 1 GiB: MPI counts are int.
  for (long long off = 0; off < n; off += 1LL << 30)
    MPI_Bcast(out.data() + off, static_cast<int>(std::min(n - off, 1LL << 30)), MPI_CHAR, 0, PETSC_COMM_WORLD);
  return out;
}

Runtime::~Runtime() {
  PetscFinalize();
}

void Runtime::abort(int status) {
  MPI_Abort(PETSC_COMM_WORLD, status);
  std::abort();  // MPI_Abort does not return; this keeps [[noreturn]] honest
}

bool Runtime::first_process() {
  // Open MPI's and MPICH's (PMI) rank variables; none outside mpirun.
  for (const char* var : {"OMPI_COMM_WORLD_RANK", "PMI_RANK"})
    if (const char* r = std::getenv(var)) return std::strcmp(r, "0") == 0;
  return true;
}

}  // namespace ghostflip::decomposition
