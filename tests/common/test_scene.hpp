#pragma once
// Scenes built in code for tests (written to a temporary TOML file so they go
// through the same loader as users' scenes).
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "src/scene/scene.hpp"

namespace ghostflip::test {

inline Scene scene_from_text(const std::string& toml, const std::vector<std::string>& overrides = {}) {
  char path[] = "/tmp/ghostflip_test_sceneXXXXXX";
  const int fd = mkstemp(path);
  if (fd >= 0) close(fd);
  { std::ofstream(path) << toml; }
  Scene s = load_scene(path, overrides);
  std::remove(path);
  return s;
}

/// TOML of a closed 1 m box of `cells` per axis holding one fluid block from
/// the origin to block_max; `top` goes before the first table (top-level keys
/// such as effects), `tables` after the block (solids, [time], ...).
inline std::string box_scene_text(const std::string& name, int cells, const std::string& block_max,
                                  const std::string& top = "", const std::string& tables = "") {
  const std::string n = std::to_string(cells);
  return "name = \"" + name + "\"\n" + top + "\n[domain]\nsize = [1.0, 1.0, 1.0]\ncells = [" + n + ", " + n + ", " + n +
         "]\n[[fluid.block]]\nmin = [0.0, 0.0, 0.0]\nmax = " + block_max + "\n" + tables;
}

}  // namespace ghostflip::test
