#pragma once
// The MPI communicator behind a Decomposition, for the modules that hand it
// to PETSc or HDF5 themselves (the pressure solver's KSP, the collective HDF5
// writer). Everything else uses Decomposition's own collectives.
#include <mpi.h>

#include "decomposition/decomposition.hpp"

namespace ghostflip::decomposition {

struct Decomposition::Native {
  MPI_Comm comm = MPI_COMM_NULL;
};

inline const Decomposition::Native& native(const Decomposition& d) {
  return *d.native_;
}
inline MPI_Comm comm(const Decomposition& d) {
  return native(d).comm;
}

/// Counts a reduction in traffic() (migration.cpp keeps the counters).
void count_reduction();

}  // namespace ghostflip::decomposition
