#pragma once
// Particles of one rank, as a structure of arrays.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "src/core/vec3.hpp"

namespace ghostflip::particles {

using core::Vec3;

/// Whether an attribute goes into the frames (Written) or is working data of
/// a stage that only migrates with the particles (Hidden).
enum class Output { Written, Hidden };

/// Handle of one named per-particle attribute, from Particles::add or find.
/// A halo (Decomposition::gather_halo_particles) carries the owner's
/// attributes in the same order, so a handle reads the halo's copy too.
class Attribute {
 public:
  Attribute() = default;
  explicit operator bool() const { return slot_ >= 0; }

 private:
  friend class Particles;
  explicit Attribute(int slot) : slot_(slot) {}
  int slot_ = -1;
};

/// The particles a rank owns (those whose cell it owns). Every attribute is one
/// array; stages add their own scalar attributes with add(), so that a stage
/// that does not run costs no memory, and migration moves every attribute
/// without knowing what it is. Not collective.
class Particles {
 public:
  std::vector<Vec3> position;
  std::vector<Vec3> velocity;
  std::vector<double> mass;      ///< m0: the mass of the particle (Eq. 16 sums these)
  std::vector<std::int64_t> id;  ///< globally unique, stable over the run

  size_t size() const { return position.size(); }

  /// Adds a named per-particle attribute (zero-initialised).
  Attribute add(const std::string& name, Output output = Output::Written);
  /// The attribute of that name, or an empty handle when no stage added it.
  Attribute find(const std::string& name) const;
  /// The attribute of that name; its absence is a bug (std::logic_error naming it).
  Attribute require(const std::string& name) const;
  std::vector<double>& operator[](Attribute a) { return extra_[checked(a)].values; }
  const std::vector<double>& operator[](Attribute a) const { return extra_[checked(a)].values; }

  /// Every attribute by position (for writers and tests that list them).
  size_t attribute_count() const { return extra_.size(); }
  const std::string& attribute_name(size_t n) const { return extra_[n].name; }
  bool attribute_written(size_t n) const { return extra_[n].output == Output::Written; }
  const std::vector<double>& attribute_values(size_t n) const { return extra_[n].values; }

  void resize(size_t n);
  void reserve(size_t n);
  /// Appends one particle; extra attributes are zero.
  void push_back(const Vec3& x, const Vec3& v, double m, std::int64_t pid);
  /// Keeps the particles for which keep[i] is true, in order.
  void compact(const std::vector<char>& keep);
  /// Reorders so that new index n holds old index order[n] (order must be a
  /// permutation), one array (a vector's component) at a time through an
  /// 8-byte scratch per particle; the arrays keep their allocations.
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
  /// An empty set with the same attributes (names, order, output), e.g. for a halo.
  Particles empty_like() const;

 private:
  struct Extra {
    std::string name;
    Output output;
    std::vector<double> values;
  };
  size_t checked(Attribute a) const;
  std::vector<Extra> extra_;
};

}  // namespace ghostflip::particles
