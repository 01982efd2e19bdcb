#pragma once
// Optional modules: shared objects beside the executable that hold the code
// of heavy libraries a run may not need (the VTK module, ghostflip_vtk.so).
// A module is loaded the first time a run asks for one of its symbols, so a
// run that does not mesh a surface never maps VTK. Its undefined symbols
// resolve against the executable, which exports its own.
#include <string>

namespace ghostflip::core {

/// The directory of the running executable (/proc/self/exe).
std::string executable_dir();

/// The address of `symbol` in the module `name` (<name>.so in
/// executable_dir()), loading the module once. `needed_by` names what asked
/// for it (for the message). Throws core::InputError naming the file and the
/// loader's reason when the module or the symbol is missing.
void* module_address(const std::string& name, const char* symbol, const std::string& needed_by);

template <class F>
F module_symbol(const std::string& name, const char* symbol, const std::string& needed_by) {
  return reinterpret_cast<F>(module_address(name, symbol, needed_by));
}

}  // namespace ghostflip::core
