#pragma once
// PETSc log events (-log_view shows where a step spends its time, per rank),
// behind an interface without PETSc or MPI headers: a module registers its
// own events when it is constructed, so a stage the scene does not name adds
// none.
namespace ghostflip::core {

/// A PETSc log event, registered by name on first use (after PetscInitialize;
/// a name registered twice gives the same event). Not collective.
class Event {
 public:
  explicit Event(const char* name);
  void begin() const;
  void end() const;

 private:
  int id_;  // a PetscLogEvent
};

/// Scoped event: begins on construction, ends on destruction.
class Phase {
 public:
  explicit Phase(const Event& e) : e_(e) { e_.begin(); }
  ~Phase() { e_.end(); }
  Phase(const Phase&) = delete;
  Phase& operator=(const Phase&) = delete;

 private:
  const Event& e_;
};

}  // namespace ghostflip::core
