// A build without the CUDA path (GHOSTFLIP_CUDA=OFF, or no nvcc): the probe
// says so, and a Resident cannot be made.
#include <stdexcept>

#include "src/gpu/gpu.hpp"

namespace ghostflip::gpu {

namespace {
[[noreturn]] void absent() {
  throw std::runtime_error("this build has no CUDA path (GHOSTFLIP_CUDA=OFF: no nvcc when it was configured)");
}
}  // namespace

bool built() {
  return false;
}

DeviceInfo probe() {
  DeviceInfo info;
  info.why = "this build has no CUDA path (GHOSTFLIP_CUDA=OFF)";
  return info;
}

struct Resident::Impl {};
Resident::Resident() {
  absent();
}
Resident::~Resident() = default;
void Resident::set_particles(size_t, const double*, const double*, const double*) {
  absent();
}
void Resident::get_particles(double*, double*) const {
  absent();
}
size_t Resident::particles() const {
  return 0;
}
void Resident::set_faces(const Layout[3]) {
  absent();
}
void Resident::set_face(Face, int, const double*) {
  absent();
}
void Resident::get_face(Face, int, double*) const {
  absent();
}
double Resident::p2g(int, const P2G&, double) {
  absent();
}
double Resident::g2p(double, double) {
  absent();
}
double Resident::advect(double, double, bool) {
  absent();
}
void Resident::get_midpoints(double*) const {
  absent();
}
void Resident::set_operator(const Layout&, const double*, const float* const[3]) {
  absent();
}
double Resident::apply(const double*, double*) {
  absent();
}

void Resident::set_buckets(const Buckets&, const double*) {
  absent();
}
double Resident::ghost_density(size_t, double, double*) {
  absent();
}
double Resident::sheet_moments(size_t, double, double*, double*) {
  absent();
}

}  // namespace ghostflip::gpu
