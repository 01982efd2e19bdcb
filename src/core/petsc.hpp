#pragma once
// PETSc error checks and owning handles. Only the modules that call PETSc
// (decomposition/, pressure/) include this header.
#include <petscdm.h>
#include <petscksp.h>

#include <stdexcept>
#include <string>
#include <utility>

#include "src/core/error.hpp"

namespace ghostflip::core {

/// Throws when a PETSc call failed (PETSc has already printed its trace).
inline void petsc_check(PetscErrorCode ierr, const char* call) {
  if (ierr != 0) throw std::runtime_error(std::string("PETSc call failed: ") + call);
}

/// Owns one PETSc object and destroys it on every exit path (PETSc objects
/// are reference counted handles; a null handle is empty).
template <class T, PetscErrorCode (*Destroy)(T*)>
class Owned {
 public:
  Owned() = default;
  explicit Owned(T h) : h_(h) {}
  ~Owned() { reset(); }
  Owned(Owned&& o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
  Owned& operator=(Owned&& o) noexcept {
    if (this != &o) {
      reset();
      h_ = std::exchange(o.h_, nullptr);
    }
    return *this;
  }
  Owned(const Owned&) = delete;
  Owned& operator=(const Owned&) = delete;

  T get() const { return h_; }
  operator T() const { return h_; }  // NOLINT(google-explicit-constructor): passes to PETSc calls as the handle
  /// For PETSc's create functions: destroys the current object, returns the slot.
  T* out() {
    reset();
    return &h_;
  }
  void reset() {
    if (h_) Destroy(&h_);
    h_ = nullptr;
  }

 private:
  T h_ = nullptr;
};

/// A boolean option (-name, -name 1|0|true|false|yes|no|on|off): the
/// default when absent; a value PETSc cannot read is an input error naming
/// the option (exit 2), not a PETSc trace.
inline bool option_bool(const char* prefix, const char* name, bool fallback) {
  char value[64] = "";
  PetscBool set = PETSC_FALSE;
  petsc_check(PetscOptionsGetString(nullptr, prefix, name, value, sizeof value, &set), "PetscOptionsGetString");
  if (!set) return fallback;
  if (value[0] == '\0') return true;  // the bare flag
  PetscBool on = PETSC_FALSE;
  PetscPushErrorHandler(PetscReturnErrorHandler, nullptr);
  const PetscErrorCode ierr = PetscOptionsStringToBool(value, &on);
  PetscPopErrorHandler();
  if (ierr != 0)
    throw InputError(std::string("option ") + name + ": '" + value +
                     "', expected 1, 0, true, false, yes, no, on or off");
  return on == PETSC_TRUE;
}

using OwnedMat = Owned<Mat, MatDestroy>;
using OwnedVec = Owned<Vec, VecDestroy>;
using OwnedKSP = Owned<KSP, KSPDestroy>;
using OwnedDM = Owned<DM, DMDestroy>;
using OwnedNullSpace = Owned<MatNullSpace, MatNullSpaceDestroy>;

}  // namespace ghostflip::core

#define GF_PETSC(call) ::ghostflip::core::petsc_check((call), #call)
