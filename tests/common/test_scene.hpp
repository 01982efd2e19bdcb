#pragma once
// Scenes built in code for tests (written to a temporary TOML file so they go
// through the same loader as users' scenes).
#include <cstdio>
#include <fstream>
#include <string>
#include <unistd.h>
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

}  // namespace ghostflip::test
