#pragma once
// Particles of one rank, as a structure of arrays.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "src/core/vec3.hpp"

namespace ghostflip {

/// The particles a rank owns (those whose cell it owns). Every attribute is one
/// array; stages add their own scalar attributes with add_attribute(), so that a
/// stage that does not run costs no memory, and migration moves every attribute
/// without knowing what it is.
class Particles {
 public:
  std::vector<Vec3> position;
  std::vector<Vec3> velocity;
  std::vector<double> mass;      ///< m0: the mass of the particle (Eq. 16 sums these)
  std::vector<std::int64_t> id;  ///< globally unique, stable over the run

  size_t size() const { return position.size(); }

  /// Adds a named per-particle attribute (zero-initialised); returns its slot.
  /// output = false: working data of a stage, migrated but not written to frames.
  size_t add_attribute(const std::string& name, bool output = true);
  bool attribute_output(size_t slot) const { return output_[slot]; }
  /// Slot of an attribute, or -1 when no stage added it.
  long find_attribute(const std::string& name) const;
  std::vector<double>& attribute(size_t slot) { return extra_[slot].second; }
  const std::vector<double>& attribute(size_t slot) const { return extra_[slot].second; }
  const std::string& attribute_name(size_t slot) const { return extra_[slot].first; }
  size_t attribute_count() const { return extra_.size(); }

  void resize(size_t n);
  void reserve(size_t n);
  /// Appends one particle; extra attributes are zero.
  void push_back(const Vec3& x, const Vec3& v, double m, std::int64_t pid);
  /// Keeps the particles for which keep[i] is true, in order.
  void compact(const std::vector<char>& keep);
  /// Reorders in place so that new index n holds old index order[n]
  /// (order must be a permutation).
  void permute(const std::vector<unsigned>& order);

  /// Bytes of one packed particle (for migration and halo buffers).
  size_t packed_bytes() const {
    return sizeof(Vec3) * 2 + sizeof(double) + sizeof(std::int64_t) + sizeof(double) * extra_.size();
  }
  void pack(size_t i, char* out) const;
  /// Overwrites particle i with a packed record.
  void unpack(size_t i, const char* in);
  /// Appends one particle from a packed record.
  void unpack_append(const char* in);

 private:
  std::vector<std::pair<std::string, std::vector<double>>> extra_;
  std::vector<bool> output_;
};

}  // namespace ghostflip
