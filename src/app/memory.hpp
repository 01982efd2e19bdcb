#pragma once
// Whether a run fits in memory, estimated before anything is allocated: a
// 1024^3 grid under a 16 GB limit allocated for 31 s before malloc failed
// with a PETSc trace.
#include <string>

#include "src/scene/scene.hpp"

namespace ghostflip::app {

/// Bytes a whole job needs, from a model measured on the dam break with the
/// paper's effects and the surface at 1 rank (peak RSS, docs/performance.md):
/// kBaseBytes per process (MPI, PETSc, VTK and the rest), kCellBytes per
/// cell and kParticleBytes per seeded particle.
inline constexpr double kBaseBytes = 100.0 * (1 << 20), kCellBytes = 260, kParticleBytes = 290;

/// Particles the scene seeds: its fluid regions' volumes (overlaps and
/// solids not taken off, so at least the count) over d0^3.
double seeded_particles(const scene::Scene& s);

/// The memory a process may use: the smallest of the machine's physical
/// memory, its cgroup's limit (v2 memory.max, v1 memory.limit_in_bytes)
/// shared among node_ranks processes, and the process's RLIMIT_AS and
/// RLIMIT_DATA; `source` names which one it is.
double memory_limit_per_rank(int node_ranks, std::string& source);

/// Throws core::InputError when the estimate per rank exceeds
/// limit_per_rank (the smallest over the ranks, so that all ranks agree),
/// naming both and `source`. Not collective.
void check_memory(const scene::Scene& s, int ranks, double limit_per_rank, const std::string& source);

/// This process's peak resident memory so far (bytes; VmHWM of
/// /proc/self/status, 0 where there is none). Not collective.
double peak_resident_bytes();

/// This process's proportional set size now (bytes; Pss of
/// /proc/self/smaps_rollup, 0 where there is none): its resident pages with
/// each page shared among n processes counted 1/n, so that a job's ranks
/// summed count the shared libraries' pages once, as the machine holds
/// them. The kernel keeps no peak of it. Not collective.
double proportional_bytes();

}  // namespace ghostflip::app
