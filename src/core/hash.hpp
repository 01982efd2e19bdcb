#pragma once
// splitmix64's finaliser: a stateless 64-bit hash. The seed jitter uses it so
// that a particle's jitter depends on (seed, id) only, not on which rank
// seeds it; the checkpoint's checksums use it per element.
#include <cstdint>

namespace ghostflip::core {

inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

}  // namespace ghostflip::core
