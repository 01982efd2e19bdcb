#include "src/core/module.hpp"

#include <dlfcn.h>

#include <filesystem>
#include <map>
#include <mutex>
#include <utility>

#include "src/core/error.hpp"

namespace ghostflip::core {

std::string executable_dir() {
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string(".") : exe.parent_path().string();
}

void* module_address(const std::string& name, const char* symbol, const std::string& needed_by) {
  static std::mutex lock;
  static std::map<std::string, std::pair<void*, std::string>> loaded;  // never closed: its code runs until exit
  const std::lock_guard<std::mutex> hold(lock);
  auto& [handle, path] = loaded[name];
  if (!handle) {
    // Beside the executable (a build folder), or where `cmake --install`
    // puts it, lib/ghostflip/ beside the installed bin/.
    const std::string dir = executable_dir();
    const std::string candidates[2] = {dir + "/" + name + ".so", dir + "/../lib/ghostflip/" + name + ".so"};
    std::string why;
    for (const std::string& c : candidates) {
      if (!std::filesystem::exists(c)) continue;
      // RTLD_NOW: a symbol the executable lacks fails here, with its name,
      // not later in the middle of a run.
      handle = dlopen(c.c_str(), RTLD_NOW | RTLD_LOCAL);
      if (handle) {
        path = c;
        break;
      }
      const char* e = dlerror();
      why = c + ": " + (e ? e : "unknown reason");
    }
    if (!handle) {
      loaded.erase(name);
      throw InputError(needed_by + " needs the module " + name + ".so, which " +
                       (why.empty() ? "is in neither " + candidates[0] + " nor " + candidates[1]
                                    : "cannot be loaded (" + why + ")") +
                       "; build it with the executable (cmake --build BUILD --target ghostflip builds both) and "
                       "keep it beside it, or install both (cmake --install BUILD)");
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
