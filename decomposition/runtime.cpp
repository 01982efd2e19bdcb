#include "decomposition/runtime.hpp"

#include <petscsys.h>

#include <cstdlib>
#include <cstring>
#include <stdexcept>

namespace ghostflip::decomposition {

Runtime::Runtime(int& argc, char**& argv) {
  if (PetscInitialize(&argc, &argv, nullptr, nullptr) != 0) throw std::runtime_error("PetscInitialize failed");
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank_);
  MPI_Comm_size(PETSC_COMM_WORLD, &size_);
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
