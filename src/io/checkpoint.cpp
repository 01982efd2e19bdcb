#include "src/io/checkpoint.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <stdexcept>

#include "decomposition/native.hpp"
#include "src/core/error.hpp"
#include "src/core/hash.hpp"
#include "src/io/hdf5.hpp"

namespace fs = std::filesystem;

namespace ghostflip::io {

using core::Box3i;
using core::Index3;
using decomposition::Decomposition;
using grid::Stagger;

namespace {

constexpr const char* kFormat = "ghostflip checkpoint";
constexpr long long kVersion = 1;

// --- checksums ---
// A dataset's checksum is the sum over its elements of a 31-bit hash of the
// element's bits and its index in the dataset: order-independent, so each
// rank sums its own part and one reduction adds them, whatever the
// decomposition that wrote or reads it; 2^32 elements stay within long long.

using core::mix64;
template <class T>
long long hash(const T& v, std::uint64_t index) {
  static_assert(sizeof(T) == 8);
  std::uint64_t bits = 0;
  std::memcpy(&bits, &v, 8);
  return static_cast<long long>(mix64(bits ^ mix64(index)) >> 33);
}
/// Hash sum of n values that are elements first, first + 1, ... of a dataset.
template <class T>
long long hash_run(const T* v, size_t n, std::uint64_t first) {
  long long s = 0;
  for (size_t k = 0; k < n; ++k) s += hash(v[k], first + k);
  return s;
}

/// Points of a stagger's lattice per axis: cells, one more along a face's normal.
Index3 lattice(const grid::GridGeometry& g, Stagger s) {
  Index3 n = g.cells;
  if (grid::normal_axis(s) >= 0) ++n[grid::normal_axis(s)];
  return n;
}
/// Hash sum of a field's values over box b, indexed in the (nz, ny, nx) lattice n.
long long hash_box(const grid::Field& f, const Box3i& b, const Index3& n) {
  long long s = 0;
  grid::for_each(b, [&](int i, int j, int k) {
    const std::uint64_t index =
        static_cast<std::uint64_t>(i) + static_cast<std::uint64_t>(n[0]) * (j + static_cast<std::uint64_t>(n[1]) * k);
    s += hash(f(i, j, k), index);
  });
  return s;
}
/// Owned values of f, x fastest, for write_box.
std::vector<double> owned_values(const grid::Field& f) {
  std::vector<double> v;
  v.reserve(static_cast<size_t>(f.owned().volume()));
  grid::for_each(f.owned(), [&](int i, int j, int k) { v.push_back(f(i, j, k)); });
  return v;
}
/// Carried names use '/' between stage and member; HDF5 names take '.'.
std::string h5name(std::string name) {
  std::replace(name.begin(), name.end(), '/', '.');
  return name;
}

void set_checksum(hid_t group, const char* name, long long sum) {
  hid_t d = h5::id(H5Dopen2(group, name, H5P_DEFAULT), name);
  h5::write_attr_int64(d, "checksum", sum);
  H5Dclose(d);
}

// --- writing ---

class Saver : public stage::Carry {
 public:
  Saver(const Decomposition& dec, hid_t file, hid_t xfer) : dec_(dec), xfer_(xfer) {
    numbers_ = h5::id(H5Gcreate2(file, "carried", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), "carried");
    fields_ = h5::id(H5Gcreate2(file, "fields", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), "fields");
  }
  ~Saver() override {
    H5Gclose(numbers_);
    H5Gclose(fields_);
  }
  Saver(const Saver&) = delete;
  Saver& operator=(const Saver&) = delete;
  void number(const std::string& name, double& v) override {
    if (!(dec_.max(v) == v && dec_.min(v) == v) && !std::isnan(v))
      throw std::logic_error("carried value " + name + " differs between ranks");
    h5::write_attr_double(numbers_, h5name(name).c_str(), v);
  }
  void count(const std::string& name, long long& v) override {
    if (dec_.max(v) != v || -dec_.max(-v) != v)
      throw std::logic_error("carried count " + name + " differs between ranks");
    h5::write_attr_int64(numbers_, h5name(name).c_str(), v);
  }
  void field(const std::string& name, grid::Field& f) override {
    const Index3 n = lattice(dec_.geometry(), f.stagger());
    const std::string h = h5name(name);
    h5::write_box(fields_, h.c_str(), H5T_NATIVE_DOUBLE, n, f.owned(), owned_values(f), xfer_);
    set_checksum(fields_, h.c_str(), dec_.sum(hash_box(f, f.owned(), n)));
  }

 private:
  const Decomposition& dec_;
  hid_t xfer_, numbers_ = -1, fields_ = -1;
};

template <class T>
void write_column(hid_t g, const char* name, hid_t type, const T* data, long long count, long long offset,
                  long long total, int width, hid_t xfer, const Decomposition& dec) {
  h5::write_rows(g, name, type, data, count, offset, total, width, xfer);
  const size_t n = static_cast<size_t>(count) * static_cast<size_t>(width);
  set_checksum(g, name, dec.sum(hash_run(data, n, static_cast<std::uint64_t>(offset) * width)));
}

// --- reading ---

/// Collects the first error of this rank, so that every rank reaches the
/// collective decision at the end whatever failed where.
struct Errors {
  std::string first;
  template <class F>
  void attempt(F&& f) {
    if (!first.empty()) return;
    try {
      f();
    } catch (const std::exception& e) {
      first = e.what();
    }
  }
  void fail(const std::string& m) {
    if (first.empty()) first = m;
  }
};

class Loader : public stage::Carry {
 public:
  Loader(const Decomposition& dec, hid_t file, Errors& err, std::vector<long long>& sums, std::vector<long long>& want,
         std::vector<std::string>& what)
      : dec_(dec), err_(err), sums_(sums), want_(want), what_(what) {
    err.attempt([&] {
      numbers_ = h5::id(H5Gopen2(file, "carried", H5P_DEFAULT), "group carried");
      fields_ = h5::id(H5Gopen2(file, "fields", H5P_DEFAULT), "group fields");
    });
  }
  ~Loader() override {
    if (numbers_ >= 0) H5Gclose(numbers_);
    if (fields_ >= 0) H5Gclose(fields_);
  }
  Loader(const Loader&) = delete;
  Loader& operator=(const Loader&) = delete;
  void number(const std::string& name, double& v) override {
    err_.attempt([&] {
      if (!h5::has_attr(numbers_, h5name(name).c_str())) throw std::runtime_error("it lacks carried/" + h5name(name));
      v = h5::read_attr_double(numbers_, h5name(name).c_str());
    });
  }
  void optional_number(const std::string& name, double& v) override {
    err_.attempt([&] {
      if (h5::has_attr(numbers_, h5name(name).c_str())) v = h5::read_attr_double(numbers_, h5name(name).c_str());
    });
  }
  void count(const std::string& name, long long& v) override {
    err_.attempt([&] {
      if (!h5::has_attr(numbers_, h5name(name).c_str())) throw std::runtime_error("it lacks carried/" + h5name(name));
      v = h5::read_attr_int64(numbers_, h5name(name).c_str());
    });
  }
  void field(const std::string& name, grid::Field& f) override {
    // Every rank adds one entry, failed or not: the sums are reduced together.
    sums_.push_back(0);
    want_.push_back(0);
    what_.push_back("fields/" + h5name(name));
    err_.attempt([&] {
      const std::string h = h5name(name);
      const Index3 n = lattice(dec_.geometry(), f.stagger());
      const std::vector<hsize_t> d = h5::dims(fields_, h.c_str());
      if (d.size() != 3 || d[0] != hsize_t(n[2]) || d[1] != hsize_t(n[1]) || d[2] != hsize_t(n[0]))
        throw std::runtime_error("fields/" + h + " is missing or not a " + std::to_string(n[0]) + "x" +
                                 std::to_string(n[1]) + "x" + std::to_string(n[2]) + " lattice");
      h5::read_box(fields_, h.c_str(), f.ghosted(), f.data());
      sums_.back() = hash_box(f, f.owned(), n);
      hid_t ds = h5::id(H5Dopen2(fields_, h.c_str(), H5P_DEFAULT), h);
      want_.back() = h5::read_attr_int64(ds, "checksum");
      H5Dclose(ds);
    });
  }

 private:
  const Decomposition& dec_;
  Errors& err_;
  std::vector<long long>& sums_;
  std::vector<long long>& want_;
  std::vector<std::string>& what_;
  hid_t numbers_ = -1, fields_ = -1;
};

/// A file access list for reading without HDF5's file locks (parallel file
/// systems often lack them, and nothing writes a finished checkpoint).
hid_t read_fapl() {
  hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  H5Pset_file_locking(fapl, false, true);
  return fapl;
}

/// HDF5's own error stack printing off while this object lives: a damaged
/// file is reported once, as an InputError naming it.
struct QuietHdf5 {
  H5E_auto2_t func = nullptr;
  void* data = nullptr;
  QuietHdf5() {
    H5Eget_auto2(H5E_DEFAULT, &func, &data);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  ~QuietHdf5() { H5Eset_auto2(H5E_DEFAULT, func, data); }
  QuietHdf5(const QuietHdf5&) = delete;
  QuietHdf5& operator=(const QuietHdf5&) = delete;
};

}  // namespace

std::string checkpoint_name(long long steps) {
  char b[48];
  std::snprintf(b, sizeof b, "checkpoint_%09lld.h5", steps);
  return b;
}

std::vector<std::string> list_checkpoints(const std::string& folder) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(folder, ec)) {
    const std::string n = e.path().filename().string();
    // Exactly checkpoint_<9 digits>.h5: a user's checkpoint_old.h5 would sort
    // after every real one and be taken for the newest.
    if (n.size() == 23 && n.rfind("checkpoint_", 0) == 0 && n.compare(20, 3, ".h5") == 0 &&
        std::all_of(n.begin() + 11, n.begin() + 20, [](char ch) { return ch >= '0' && ch <= '9'; }))
      out.push_back(n);
  }
  std::sort(out.begin(), out.end());
  return out;
}

void write_checkpoint(const std::string& path, sim::Simulation& sim, const CheckpointHeader& h) {
  const Decomposition& dec = sim.state().dec;
  const particles::Particles& p = sim.particles();
  const std::string tmp = path + ".tmp";
  hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  h5::check(H5Pset_fapl_mpio(fapl, decomposition::comm(dec), MPI_INFO_NULL), "H5Pset_fapl_mpio");
  hid_t file = h5::id(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl), tmp);
  H5Pclose(fapl);
  hid_t xfer = H5Pcreate(H5P_DATASET_XFER);
  h5::check(H5Pset_dxpl_mpio(xfer, H5FD_MPIO_COLLECTIVE), "H5Pset_dxpl_mpio");
  const long long count = static_cast<long long>(p.size()), offset = dec.exscan(count), total = dec.sum(count);
  h5::write_attr_string(file, "format", kFormat);
  h5::write_attr_int64(file, "version", kVersion);
  h5::write_attr_string(file, "scene_file", h.scene_file);
  h5::write_attr_string(file, "scene_text", h.scene_text);
  std::string overrides;
  for (const std::string& o : h.overrides) overrides += o + "\n";
  h5::write_attr_string(file, "overrides", overrides);
  h5::write_attr_string(file, "pipeline", h.pipeline);
  h5::write_attr_string(file, "petsc_options", h.petsc_options);
  h5::write_attr_int64(file, "ranks", dec.size());
  {
    std::string split;  // "24,24;48;12,12,12,12"
    const std::array<std::vector<int>, 3> ranges = dec.ranges();
    for (int a = 0; a < 3; ++a) {
      if (a) split += ";";
      for (size_t r = 0; r < ranges[a].size(); ++r) {
        if (r) split += ",";
        split += std::to_string(ranges[a][r]);
      }
    }
    h5::write_attr_string(file, "split", split);
  }
  h5::write_attr_int64(file, "frame", h.frame);
  h5::write_attr_int64(file, "frame_substeps", h.frame_substeps);
  h5::write_attr_double(file, "time", sim.time());
  h5::write_attr_int64(file, "steps", sim.steps());
  h5::write_attr_int64(file, "particles", total);
  h5::write_attr_string(file, "frame_records", h.frame_records);
  {
    hid_t g = h5::id(H5Gcreate2(file, "meshes", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), "meshes");
    for (const auto& [series, records] : h.mesh_records) h5::write_attr_string(g, series.c_str(), records);
    H5Gclose(g);
  }
  {
    hid_t g = h5::id(H5Gcreate2(file, "particles", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), "particles");
    static_assert(sizeof(core::Vec3) == 3 * sizeof(double));
    write_column(g, "rank_counts", H5T_NATIVE_INT64, &count, 1, dec.rank(), dec.size(), 1, xfer, dec);
    write_column(g, "position", H5T_NATIVE_DOUBLE, reinterpret_cast<const double*>(p.position.data()), count, offset,
                 total, 3, xfer, dec);
    write_column(g, "velocity", H5T_NATIVE_DOUBLE, reinterpret_cast<const double*>(p.velocity.data()), count, offset,
                 total, 3, xfer, dec);
    write_column(g, "mass", H5T_NATIVE_DOUBLE, p.mass.data(), count, offset, total, 1, xfer, dec);
    write_column(g, "id", H5T_NATIVE_INT64, p.id.data(), count, offset, total, 1, xfer, dec);
    hid_t a = h5::id(H5Gcreate2(g, "attributes", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), "attributes");
    for (size_t k = 0; k < p.attribute_count(); ++k)
      write_column(a, p.attribute_name(k).c_str(), H5T_NATIVE_DOUBLE, p.attribute_values(k).data(), count, offset,
                   total, 1, xfer, dec);
    H5Gclose(a);
    H5Gclose(g);
  }
  {
    Saver saver(dec, file, xfer);
    sim.carry(saver);
  }
  H5Pclose(xfer);
  h5::check(H5Fclose(file), "H5Fclose " + tmp);
  int ok = 1;
  if (dec.rank() == 0) {
    std::error_code ec;
    fs::rename(tmp, path, ec);
    ok = !ec;
  }
  if (!dec.broadcast(ok)) throw std::runtime_error("cannot rename " + tmp + " to " + path);
}

CheckpointHeader read_checkpoint_header(const std::string& file) {
  std::string path = file;
  std::error_code ec;
  if (fs::is_directory(file, ec)) {
    const std::vector<std::string> all = list_checkpoints(file);
    if (all.empty())
      throw core::InputError(file +
                             ": no checkpoint_*.h5 in this folder (a run writes them with "
                             "output.checkpoint_every=N, and when stopped by SIGTERM, SIGINT or SIGUSR1)");
    path = (fs::path(file) / all.back()).string();
  }
  if (!fs::is_regular_file(path, ec)) throw core::InputError(path + ": no such checkpoint file");
  QuietHdf5 quiet;
  if (H5Fis_hdf5(path.c_str()) <= 0)
    throw core::InputError(path + ": not an HDF5 file (a ghostflip checkpoint is checkpoint_*.h5)");
  hid_t fapl = read_fapl();
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, fapl);
  H5Pclose(fapl);
  if (f < 0) throw core::InputError(path + ": HDF5 cannot open it (truncated or damaged)");
  CheckpointHeader h;
  h.path = path;
  try {
    if (!h5::has_attr(f, "format") || h5::read_attr_string(f, "format") != kFormat)
      throw core::InputError(path + ": not a ghostflip checkpoint (no attribute format = \"" + kFormat +
                             "\"; frame files cannot be restarted from)");
    const long long version = h5::read_attr_int64(f, "version");
    if (version != kVersion)
      throw core::InputError(path + ": checkpoint format version " + std::to_string(version) + ", this build reads " +
                             std::to_string(kVersion));
    h.scene_file = h5::read_attr_string(f, "scene_file");
    h.scene_text = h5::read_attr_string(f, "scene_text");
    const std::string overrides = h5::read_attr_string(f, "overrides");
    for (size_t at = 0, nl; (nl = overrides.find('\n', at)) != std::string::npos; at = nl + 1)
      h.overrides.push_back(overrides.substr(at, nl - at));
    h.pipeline = h5::read_attr_string(f, "pipeline");
    if (h5::has_attr(f, "petsc_options")) h.petsc_options = h5::read_attr_string(f, "petsc_options");
    h.ranks = static_cast<int>(h5::read_attr_int64(f, "ranks"));
    if (h5::has_attr(f, "split")) {
      const std::string split = h5::read_attr_string(f, "split");
      long long procs = 1;
      size_t a = 0, at = 0;
      while (a < 3 && at <= split.size()) {
        const size_t end = std::min(split.find(';', at), split.size());
        const std::string axis = split.substr(at, end - at);
        for (size_t p = 0; p <= axis.size();) {
          const size_t comma = std::min(axis.find(',', p), axis.size());
          h.split[a].push_back(std::stoi(axis.substr(p, comma - p)));
          p = comma + 1;
        }
        procs *= static_cast<long long>(h.split[a].size());
        ++a;
        at = end + 1;
      }
      if (a != 3 || procs != h.ranks) throw std::runtime_error("its split '" + split + "' is damaged");
    }
    h.frame = static_cast<int>(h5::read_attr_int64(f, "frame"));
    h.frame_substeps = h5::read_attr_int64(f, "frame_substeps");
    h.time = h5::read_attr_double(f, "time");
    h.steps = h5::read_attr_int64(f, "steps");
    h.particles = h5::read_attr_int64(f, "particles");
    h.frame_records = h5::read_attr_string(f, "frame_records");
    hid_t g = h5::id(H5Gopen2(f, "meshes", H5P_DEFAULT), "group meshes");
    H5O_info_t info;
    H5Oget_info2(g, &info, H5O_INFO_NUM_ATTRS);
    for (hsize_t k = 0; k < info.num_attrs; ++k) {
      char name[256];
      H5Aget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, name, sizeof name, H5P_DEFAULT);
      h.mesh_records.emplace_back(name, h5::read_attr_string(g, name));
    }
    H5Gclose(g);
  } catch (const core::InputError&) {
    H5Fclose(f);
    throw;
  } catch (const std::exception& e) {
    H5Fclose(f);
    throw core::InputError(path + ": damaged checkpoint (" + e.what() + ")");
  }
  H5Fclose(f);
  return h;
}

void read_checkpoint(const CheckpointHeader& h, sim::Simulation& sim) {
  const Decomposition& dec = sim.state().dec;
  particles::Particles& p = sim.state().particles;
  Errors err;
  std::vector<long long> sums, want;
  std::vector<std::string> what;
  QuietHdf5 quiet;
  // Each rank opens the file itself and reads its part independently: no
  // HDF5 collective can then be left waiting for a rank that failed.
  hid_t fapl = read_fapl();
  const hid_t f = H5Fopen(h.path.c_str(), H5F_ACC_RDONLY, fapl);
  H5Pclose(fapl);
  if (f < 0) err.fail("HDF5 cannot open it");
  hid_t g = -1, attrs = -1;
  // The rows this rank reads: its own on the rank count that wrote them, an
  // even block otherwise (then redistributed to the owners).
  long long offset = 0, count = 0;
  err.attempt([&] {
    g = h5::id(H5Gopen2(f, "particles", H5P_DEFAULT), "group particles");
    attrs = h5::id(H5Gopen2(g, "attributes", H5P_DEFAULT), "group particles/attributes");
    const std::vector<hsize_t> d = h5::dims(g, "rank_counts");
    if (d.size() != 1 || d[0] != hsize_t(h.ranks)) throw std::runtime_error("particles/rank_counts is damaged");
    if (h.ranks == dec.size()) {
      std::vector<long long> counts(static_cast<size_t>(h.ranks));
      h5::read_rows(g, "rank_counts", H5T_NATIVE_INT64, counts.data(), h.ranks, 0, 1);
      for (int r = 0; r < dec.rank(); ++r) offset += counts[r];
      count = counts[dec.rank()];
    } else {
      offset = h.particles * dec.rank() / dec.size();
      count = h.particles * (dec.rank() + 1) / dec.size() - offset;
    }
    if (offset < 0 || count < 0 || offset + count > h.particles) throw std::runtime_error("particle counts disagree");
  });
  // Every column in the same order on every rank (the sums are reduced together).
  auto column = [&](hid_t group, const std::string& name, hid_t type, auto* data, int width) {
    sums.push_back(0);
    want.push_back(0);
    what.push_back(std::string(group == attrs ? "particles/attributes/" : "particles/") + name);
    err.attempt([&] {
      const std::vector<hsize_t> d = h5::dims(group, name.c_str());
      if (d.empty() || d[0] != hsize_t(h.particles) || (width > 1 && (d.size() != 2 || d[1] != hsize_t(width))))
        throw std::runtime_error("it lacks " + what.back() + " for " + std::to_string(h.particles) +
                                 " particles (written by a scene with other effects?)");
      h5::read_rows(group, name.c_str(), type, data, count, offset, width);
      sums.back() = hash_run(data, static_cast<size_t>(count) * width, static_cast<std::uint64_t>(offset) * width);
      hid_t ds = h5::id(H5Dopen2(group, name.c_str(), H5P_DEFAULT), name);
      want.back() = h5::read_attr_int64(ds, "checksum");
      H5Dclose(ds);
    });
  };
  p.resize(static_cast<size_t>(count));
  column(g, "position", H5T_NATIVE_DOUBLE, reinterpret_cast<double*>(p.position.data()), 3);
  column(g, "velocity", H5T_NATIVE_DOUBLE, reinterpret_cast<double*>(p.velocity.data()), 3);
  column(g, "mass", H5T_NATIVE_DOUBLE, p.mass.data(), 1);
  column(g, "id", H5T_NATIVE_INT64, p.id.data(), 1);
  for (size_t k = 0; k < p.attribute_count(); ++k)
    column(attrs, p.attribute_name(k), H5T_NATIVE_DOUBLE, p[p.find(p.attribute_name(k))].data(), 1);
  err.attempt([&] {
    H5G_info_t info;
    H5Gget_info(attrs, &info);
    if (info.nlinks != p.attribute_count())
      throw std::runtime_error("its particles carry " + std::to_string(info.nlinks) +
                               " attributes, this scene's stages " + std::to_string(p.attribute_count()));
  });
  if (attrs >= 0) H5Gclose(attrs);
  if (g >= 0) H5Gclose(g);
  {
    Loader loader(dec, f, err, sums, want, what);
    sim.carry(loader);
  }
  if (f >= 0) H5Fclose(f);
  // The collective decision: any rank's error, then every checksum.
  dec.sum(sums.data(), static_cast<int>(sums.size()));
  const long long failed = dec.max(err.first.empty() ? 0LL : 1LL);
  if (failed) {
    std::vector<char> mine(err.first.begin(), err.first.end());
    if (!mine.empty()) mine.push_back('\0');
    const std::vector<char> all = dec.allgather(mine);
    throw core::InputError(h.path + ": cannot restart from it: " + std::string(all.data()));
  }
  for (size_t k = 0; k < sums.size(); ++k)
    if (sums[k] != want[k])
      throw core::InputError(h.path + ": " + what[k] +
                             " fails its checksum: the file is damaged (restart from an earlier checkpoint)");
  if (h.ranks != dec.size()) dec.redistribute(p);
  sim.restored();
}

}  // namespace ghostflip::io
