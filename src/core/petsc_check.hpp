#pragma once
#include <petscsys.h>

#include <stdexcept>
#include <string>

namespace ghostflip {

/// Throws when a PETSc call failed (PETSc has already printed its trace).
inline void petsc_check(PetscErrorCode ierr, const char* call) {
  if (ierr != 0) throw std::runtime_error(std::string("PETSc call failed: ") + call);
}

}  // namespace ghostflip

#define GF_PETSC(call) ::ghostflip::petsc_check((call), #call)
