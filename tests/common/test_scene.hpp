#pragma once
// Scenes built in code for tests (written to a temporary TOML file so they go
// through the same loader as users' scenes).
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "src/sheets/sheets.hpp"
#include "src/sim/registry.hpp"

namespace ghostflip::test {

inline scene::Scene scene_from_text(const std::string& toml, const std::vector<std::string>& overrides = {},
                                    const sim::Registry& registry = sim::Registry::standard()) {
  char path[] = "/tmp/ghostflip_test_sceneXXXXXX";
  const int fd = mkstemp(path);
  if (fd >= 0) close(fd);
  { std::ofstream(path) << toml; }
  scene::Scene s = sim::load_scene(path, overrides, registry);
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

/// The sheet stage's parameters of a scene that names thin_sheets.
inline const sheets::SheetParams& sheet_params(const scene::Scene& s) {
  return s.params<sheets::SheetParams>("thin_sheets");
}
/// The sheet stage of such a scene on particles p, outside a pipeline
/// (SheetStage::pass runs it directly).
inline sheets::SheetStage sheet_stage(const scene::Scene& s, const decomposition::Decomposition& dec,
                                      particles::Particles& p) {
  return sheets::SheetStage(sheet_params(s), s.constants, dec, p);
}

}  // namespace ghostflip::test
