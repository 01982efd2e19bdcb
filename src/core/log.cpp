#include "src/core/log.hpp"

#include <petsclog.h>

#include <map>
#include <stdexcept>
#include <string>

namespace ghostflip::core {

Event::Event(const char* name) {
  // One id per name for the whole process: PETSc would register a second
  // event of the same name (two simulations in one test program).
  static std::map<std::string, PetscLogEvent> known;
  static PetscClassId cls = 0;
  if (auto it = known.find(name); it != known.end()) {
    id_ = it->second;
    return;
  }
  if (cls == 0 && PetscClassIdRegister("ghostflip", &cls) != 0) throw std::runtime_error("PetscClassIdRegister failed");
  PetscLogEvent e = 0;
  if (PetscLogEventRegister(name, cls, &e) != 0) throw std::runtime_error(std::string("cannot register event ") + name);
  known.emplace(name, e);
  id_ = e;
}

void Event::begin() const {
  PetscLogEventBegin(static_cast<PetscLogEvent>(id_), 0, 0, 0, 0);
}
void Event::end() const {
  PetscLogEventEnd(static_cast<PetscLogEvent>(id_), 0, 0, 0, 0);
}

}  // namespace ghostflip::core
