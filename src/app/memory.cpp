#include "src/app/memory.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "src/core/error.hpp"

namespace ghostflip::app {

double seeded_particles(const scene::Scene& s) {
  double volume = 0;
  for (const auto& b : s.fluid.blocks) volume += (b.hi.x - b.lo.x) * (b.hi.y - b.lo.y) * (b.hi.z - b.lo.z);
  for (const auto& sp : s.fluid.spheres) volume += 4.0 / 3.0 * M_PI * sp.radius * sp.radius * sp.radius;
  const double d0 = s.constants.d0;
  return volume / (d0 * d0 * d0);
}

namespace {
/// The first number in a file, or 0 when it is absent or says "max".
double read_number(const char* path) {
  std::ifstream f(path);
  double v = 0;
  if (!(f >> v)) return 0;
  return v;
}
}  // namespace

double memory_limit_per_rank(int node_ranks, std::string& source) {
  const double phys = static_cast<double>(sysconf(_SC_PHYS_PAGES)) * static_cast<double>(sysconf(_SC_PAGESIZE));
  double limit = phys / node_ranks;
  source = "physical memory " + std::to_string(static_cast<long long>(phys / (1 << 20))) + " MiB shared by " +
           std::to_string(node_ranks) + " ranks";
  for (const char* cg : {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"}) {
    const double v = read_number(cg);
    // cgroup v1 reports "no limit" as a huge page-aligned number.
    if (v > 0 && v < phys && v / node_ranks < limit) {
      limit = v / node_ranks;
      source = std::string("the cgroup limit (") + cg + ") " + std::to_string(static_cast<long long>(v / (1 << 20))) +
               " MiB shared by " + std::to_string(node_ranks) + " ranks";
    }
  }
  for (const auto& [which, name] :
       {std::pair{RLIMIT_AS, "RLIMIT_AS (ulimit -v)"}, {RLIMIT_DATA, "RLIMIT_DATA (ulimit -d)"}}) {
    rlimit r{};
    if (getrlimit(which, &r) == 0 && r.rlim_cur != RLIM_INFINITY && static_cast<double>(r.rlim_cur) < limit) {
      limit = static_cast<double>(r.rlim_cur);
      source = std::string(name) + " " + std::to_string(static_cast<long long>(limit / (1 << 20))) + " MiB per rank";
    }
  }
  return limit;
}

void check_memory(const scene::Scene& s, int ranks, double limit_per_rank, const std::string& source) {
  const core::Index3& n = s.grid.cells;
  const double cells = double(n[0]) * n[1] * n[2], particles = seeded_particles(s);
  // Per rank: an even share of the grid and of the particles. A decomposition
  // that leaves some ranks without liquid concentrates the particles: the
  // limit is checked against the even share, the lower bound of the need.
  const double per_rank = kBaseBytes + (kCellBytes * cells + kParticleBytes * particles) / ranks;
  if (per_rank <= limit_per_rank) return;
  char b[512];
  std::snprintf(b, sizeof b,
                "key 'domain.cells': %dx%dx%d cells and about %.3g particles need about %.3g GiB per rank on %d "
                "ranks (%.0f B per cell, %.0f per particle, %.0f MiB per process; docs/performance.md), more than "
                "the %.3g GiB per rank that %s allows; use more nodes or fewer cells",
                n[0], n[1], n[2], particles, per_rank / (1 << 30), ranks, kCellBytes, kParticleBytes,
                kBaseBytes / (1 << 20), limit_per_rank / (1 << 30), source.c_str());
  throw core::InputError(s.file + ": " + b);
}

double proportional_bytes() {
  std::ifstream in("/proc/self/smaps_rollup");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("Pss:", 0) == 0) return std::stod(line.substr(4)) * 1024;  // "Pss:   123456 kB"
  return 0;
}

double peak_resident_bytes() {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) * 1024;  // "VmHWM:   123456 kB"
  return 0;
}

}  // namespace ghostflip::app
