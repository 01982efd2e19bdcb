#include "src/particles/particles.hpp"

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace ghostflip::particles {

Attribute Particles::add(const std::string& name, Output output) {
  if (find(name)) throw std::logic_error("particle attribute added twice: " + name);
  extra_.push_back({name, output, std::vector<double>(size(), 0.0)});
  return Attribute(static_cast<int>(extra_.size() - 1));
}

Attribute Particles::find(const std::string& name) const {
  for (size_t s = 0; s < extra_.size(); ++s)
    if (extra_[s].name == name) return Attribute(static_cast<int>(s));
  return Attribute();
}

Attribute Particles::require(const std::string& name) const {
  const Attribute a = find(name);
  if (!a) throw std::logic_error("particle attribute '" + name + "' is required but no stage added it");
  return a;
}

size_t Particles::checked(Attribute a) const {
  if (a.slot_ < 0 || static_cast<size_t>(a.slot_) >= extra_.size())
    throw std::logic_error("particle attribute handle does not belong to these particles");
  return static_cast<size_t>(a.slot_);
}

Particles Particles::empty_like() const {
  Particles p;
  for (const auto& e : extra_) p.extra_.push_back({e.name, e.output, {}});
  return p;
}

void Particles::resize(size_t n) {
  position.resize(n);
  velocity.resize(n);
  mass.resize(n);
  id.resize(n);
  for (auto& e : extra_) e.values.resize(n);
}

void Particles::reserve(size_t n) {
  position.reserve(n);
  velocity.reserve(n);
  mass.reserve(n);
  id.reserve(n);
  for (auto& e : extra_) e.values.reserve(n);
}

void Particles::push_back(const Vec3& x, const Vec3& v, double m, std::int64_t pid) {
  position.push_back(x);
  velocity.push_back(v);
  mass.push_back(m);
  id.push_back(pid);
  for (auto& e : extra_) e.values.push_back(0.0);
}

namespace {
template <class T>
void compact_array(std::vector<T>& a, const std::vector<char>& keep) {
  size_t w = 0;
  for (size_t r = 0; r < a.size(); ++r)
    if (keep[r]) a[w++] = a[r];
  a.resize(w);
}
}  // namespace

void Particles::compact(const std::vector<char>& keep) {
  compact_array(position, keep);
  compact_array(velocity, keep);
  compact_array(mass, keep);
  compact_array(id, keep);
  for (auto& e : extra_) compact_array(e.values, keep);
}

namespace {
/// a[n] = old a[order[n]]: gathered into scratch, then copied back, so a
/// keeps its allocation (and migration's slack) and the only extra memory is
/// scratch, 8 bytes per particle.
template <class T>
void permute_array(std::vector<T>& a, const std::vector<unsigned>& order, std::vector<T>& scratch) {
  scratch.resize(order.size());
  for (size_t n = 0; n < order.size(); ++n) scratch[n] = a[order[n]];
  std::copy(scratch.begin(), scratch.end(), a.begin());
}
/// The same for a vector field, one component at a time through the same
/// 8-byte scratch (three passes over the records instead of a second array
/// of 24 bytes per particle, which made the sort the job's memory peak).
void permute_components(std::vector<Vec3>& a, const std::vector<unsigned>& order, std::vector<double>& scratch) {
  scratch.resize(order.size());
  for (int c = 0; c < 3; ++c) {
    for (size_t n = 0; n < order.size(); ++n) scratch[n] = a[order[n]][c];
    for (size_t n = 0; n < order.size(); ++n) a[n][c] = scratch[n];
  }
}
}  // namespace

void Particles::permute(const std::vector<unsigned>& order) {
  // One array (or component) at a time, each gathered in order: the reads
  // follow the old order closely (a sort after a substep moves particles by
  // a few cells), so the streams run at memory speed. In place, cycle by
  // cycle, a stable sort's permutation (nearly every index shifted by a
  // little) made each cycle stride through all the arrays: a cache miss
  // per array per particle, 7-16% of the paper-size stirring box's run on
  // its two ranks (docs/performance.md).
  std::vector<double> scratch;
  permute_components(position, order, scratch);
  permute_components(velocity, order, scratch);
  permute_array(mass, order, scratch);
  for (auto& e : extra_) permute_array(e.values, order, scratch);
  std::vector<double>().swap(scratch);
  std::vector<std::int64_t> ids;
  permute_array(id, order, ids);
}

void Particles::pack(size_t i, char* out) const {
  std::memcpy(out, &position[i], sizeof(Vec3));
  out += sizeof(Vec3);
  std::memcpy(out, &velocity[i], sizeof(Vec3));
  out += sizeof(Vec3);
  std::memcpy(out, &mass[i], sizeof(double));
  out += sizeof(double);
  std::memcpy(out, &id[i], sizeof(std::int64_t));
  out += sizeof(std::int64_t);
  for (const auto& e : extra_) {
    std::memcpy(out, &e.values[i], sizeof(double));
    out += sizeof(double);
  }
}

void Particles::unpack(size_t i, const char* in) {
  std::memcpy(&position[i], in, sizeof(Vec3));
  in += sizeof(Vec3);
  std::memcpy(&velocity[i], in, sizeof(Vec3));
  in += sizeof(Vec3);
  std::memcpy(&mass[i], in, sizeof(double));
  in += sizeof(double);
  std::memcpy(&id[i], in, sizeof(std::int64_t));
  in += sizeof(std::int64_t);
  for (auto& e : extra_) {
    std::memcpy(&e.values[i], in, sizeof(double));
    in += sizeof(double);
  }
}

void Particles::unpack_append(const char* in) {
  resize(size() + 1);
  unpack(size() - 1, in);
}

}  // namespace ghostflip::particles
