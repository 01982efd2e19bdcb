#pragma once
// The MPI communicator and PETSc DMs behind a Decomposition, for the modules
// that hand them to PETSc or HDF5 themselves (the pressure solver's KSP and
// multigrid, the collective HDF5 writer, the surface grid's DMDA). Everything
// else uses Decomposition's own collectives.
#include <mpi.h>
#include <petscdm.h>

#include <array>

#include "decomposition/decomposition.hpp"

namespace ghostflip::decomposition {

struct Decomposition::Native {
  MPI_Comm comm = MPI_COMM_NULL;
  /// The DMDA of each stagger (Cell, FaceX, FaceY, FaceZ); the face DMs are
  /// null on a single rank, where no halo is exchanged.
  std::array<DM, 4> dm{};
};

inline const Decomposition::Native& native(const Decomposition& d) {
  return *d.native_;
}
inline MPI_Comm comm(const Decomposition& d) {
  return native(d).comm;
}
inline DM dm(const Decomposition& d, Stagger s) {
  return native(d).dm[static_cast<int>(s)];
}

/// Owner to ghost for data in the local-vector layout of any DMDA d (such as
/// the surface grid's, NodeGrid). Collective over d's communicator.
void fill_halo(DM d, double* local);

}  // namespace ghostflip::decomposition
