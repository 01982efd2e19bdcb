#include "src/core/module.hpp"

#include <dlfcn.h>

#include <filesystem>
#include <map>
#include <mutex>

#include "src/core/error.hpp"

namespace ghostflip::core {

std::string executable_dir() {
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string(".") : exe.parent_path().string();
}

void* module_address(const std::string& name, const char* symbol, const std::string& needed_by) {
  static std::mutex lock;
  static std::map<std::string, void*> loaded;  // never closed: its code runs until exit
  const std::lock_guard<std::mutex> hold(lock);
  void*& handle = loaded[name];
  const std::string path = executable_dir() + "/" + name + ".so";
  if (!handle) {
    // RTLD_NOW: a symbol the executable lacks fails here, with its name,
    // not later in the middle of a run.
    handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
      const char* why = dlerror();
      loaded.erase(name);
      throw InputError(needed_by + " needs the module " + path + ", which cannot be loaded (" +
                       (why ? why : "unknown reason") + "); build it with the executable (cmake --build BUILD " +
                       "--target ghostflip builds both)");
    }
  }
  dlerror();
  void* address = dlsym(handle, symbol);
  if (!address) {
    const char* why = dlerror();
    throw InputError(path + " has no " + symbol + " (" + (why ? why : "null") +
                     "): it is from another build than the executable; rebuild both");
  }
  return address;
}

}  // namespace ghostflip::core
