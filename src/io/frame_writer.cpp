#include "src/io/frame_writer.hpp"

#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

#include "decomposition/native.hpp"
#include "src/core/log.hpp"
#include "src/io/files.hpp"
#include "src/io/hdf5.hpp"

namespace fs = std::filesystem;

namespace ghostflip::io {

using core::Box3i;
using core::Index3;
using stage::GridOutput;

using h5::write_attr_double;
using h5::write_attr_string;
using h5::write_box;
using h5::write_rows;

namespace {

/// Points of a lattice output per axis: cells, or one more for nodes.
Index3 points(const Index3& cells, GridOutput::Centring c) {
  const int add = c == GridOutput::Centring::Node ? 1 : 0;
  return {cells[0] + add, cells[1] + add, cells[2] + add};
}

/// Every particle array of p into group g: position, velocity, mass, id,
/// rank and each written attribute.
void write_particles(hid_t g, const particles::Particles& p, const Decomposition& dec, hid_t xfer) {
  const long long count = static_cast<long long>(p.size());
  const long long offset = dec.exscan(count), total = dec.sum(count);
  static_assert(sizeof(core::Vec3) == 3 * sizeof(double));
  write_rows(g, "position", H5T_NATIVE_DOUBLE, reinterpret_cast<const double*>(p.position.data()), count, offset, total,
             3, xfer);
  write_rows(g, "velocity", H5T_NATIVE_DOUBLE, reinterpret_cast<const double*>(p.velocity.data()), count, offset, total,
             3, xfer);
  write_rows(g, "mass", H5T_NATIVE_DOUBLE, p.mass.data(), count, offset, total, 1, xfer);
  write_rows(g, "id", H5T_NATIVE_INT64, p.id.data(), count, offset, total, 1, xfer);
  std::vector<int> owner(p.size(), dec.rank());
  write_rows(g, "rank", H5T_NATIVE_INT, owner.data(), count, offset, total, 1, xfer);
  for (size_t a = 0; a < p.attribute_count(); ++a)
    if (p.attribute_written(a))
      write_rows(g, p.attribute_name(a).c_str(), H5T_NATIVE_DOUBLE, p.attribute_values(a).data(), count, offset, total,
                 1, xfer);
}

/// The stages' grid fields, each into /<group>/<name>.
void write_fields(hid_t file, const std::vector<GridOutput>& fields, hid_t xfer) {
  std::map<std::string, hid_t> groups;
  for (const GridOutput& o : fields) {
    auto [it, fresh] = groups.emplace(o.group, hid_t{-1});
    if (fresh) {
      it->second = h5::id(H5Gcreate2(file, o.group.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), o.group.c_str());
      write_attr_double(it->second, "spacing", o.spacing);
    }
    const Index3 n = points(o.cells, o.centring);
    if (o.type == GridOutput::Type::UInt8) {
      std::vector<unsigned char> bytes(o.values.begin(), o.values.end());
      write_box(it->second, o.name.c_str(), H5T_NATIVE_UCHAR, n, o.owned, bytes, xfer);
    } else {
      write_box(it->second, o.name.c_str(), H5T_NATIVE_DOUBLE, n, o.owned, o.values, xfer);
    }
  }
  for (auto& [name, g] : groups) H5Gclose(g);
}

}  // namespace

FrameWriter::FrameWriter(const scene::Scene& scene, const Decomposition& dec, const std::string& pipeline)
    : scene_(scene), dec_(dec), folder_(scene.output.folder), pipeline_(pipeline) {
  int ok = 1;
  std::string err;
  if (dec.rank() == 0) {
    try {
      fs::create_directories(folder_);
    } catch (const std::exception& e) {
      ok = 0;
      err = e.what();
    }
  }
  if (!dec.broadcast(ok)) throw std::runtime_error("cannot prepare the output folder " + folder_ + ": " + err);
}

void FrameWriter::write(const sim::Simulation& sim, int frame, double t) {
  core::Phase ph(event_);
  const particles::Particles& p = sim.particles();
  std::vector<GridOutput> fields;
  for (const auto& st : sim.stages())
    for (GridOutput& o : st->grid_outputs(sim.state())) fields.push_back(std::move(o));
  char name[64];
  std::snprintf(name, sizeof name, "frame_%05d.h5", frame);
  const std::string final_path = folder_ + "/" + name, tmp_path = final_path + ".tmp";

  hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  h5::check(H5Pset_fapl_mpio(fapl, decomposition::comm(dec_), MPI_INFO_NULL), "H5Pset_fapl_mpio");
  hid_t file = h5::id(H5Fcreate(tmp_path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl), tmp_path.c_str());
  H5Pclose(fapl);
  hid_t xfer = H5Pcreate(H5P_DATASET_XFER);
  h5::check(H5Pset_dxpl_mpio(xfer, H5FD_MPIO_COLLECTIVE), "H5Pset_dxpl_mpio");
  write_attr_double(file, "time", t);
  write_attr_double(file, "frame", frame);
  write_attr_string(file, "scene", scene_.resolved);
  write_attr_string(file, "pipeline", pipeline_);
  hid_t g = h5::id(H5Gcreate2(file, "particles", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), "particles");
  write_particles(g, p, dec_, xfer);
  H5Gclose(g);
  write_fields(file, fields, xfer);
  H5Pclose(xfer);
  h5::check(H5Fclose(file), "H5Fclose");

  int ok = 1;
  if (dec_.rank() == 0) {
    std::error_code ec;
    fs::rename(tmp_path, final_path, ec);
    ok = !ec;
  }
  if (!dec_.broadcast(ok)) throw std::runtime_error("cannot rename " + tmp_path);
  Record r{frame, t, dec_.sum(static_cast<long long>(p.size())), name, {}, {}};
  for (size_t a = 0; a < p.attribute_count(); ++a)
    if (p.attribute_written(a)) r.attributes.push_back(p.attribute_name(a));
  for (const GridOutput& o : fields)
    r.fields.push_back({o.series, o.group, o.name, o.centring, o.type, o.cells, o.spacing});
  frames_.push_back(std::move(r));
  if (dec_.rank() == 0) write_xdmf();
}

std::string FrameWriter::xdmf_particles(const Record& f) const {
  // A Polyvertex grid with the particles' arrays as node attributes.
  std::ostringstream x;
  x.precision(17);
  const long long np = f.particles;
  auto item = [&](const std::string& path_in, const char* type, int prec, int width) {
    std::ostringstream s;
    s << "<DataItem Dimensions=\"" << np << (width > 1 ? " " + std::to_string(width) : "") << "\" NumberType=\"" << type
      << "\" Precision=\"" << prec << "\" Format=\"HDF\">" << xml_escape(f.file) << ":/particles/" << path_in
      << "</DataItem>";
    return s.str();
  };
  auto attribute = [&](const std::string& name, const char* kind, const char* type, int prec, int width) {
    x << "    <Attribute Name=\"" << name << "\" AttributeType=\"" << kind << "\" Center=\"Node\">"
      << item(name, type, prec, width) << "</Attribute>\n";
  };
  x << "    <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << np << "\"/>\n"
    << "    <Geometry GeometryType=\"XYZ\">" << item("position", "Float", 8, 3) << "</Geometry>\n";
  attribute("velocity", "Vector", "Float", 8, 3);
  attribute("mass", "Scalar", "Float", 8, 1);
  attribute("id", "Scalar", "Int", 8, 1);
  attribute("rank", "Scalar", "Int", 4, 1);
  for (const auto& a : f.attributes) attribute(a, "Scalar", "Float", 8, 1);
  return x.str();
}

std::string FrameWriter::xdmf_lattice(const Record& f, const std::string& series) const {
  // A 3DCoRectMesh of the series' lattice (points: cells + 1 per axis, origin
  // 0) with each of its fields as a cell or node attribute.
  std::ostringstream x;
  x.precision(17);
  bool first = true;
  for (const Lattice& l : f.fields) {
    if (l.series != series) continue;
    if (first) {
      x << "    <Topology TopologyType=\"3DCoRectMesh\" Dimensions=\"" << l.cells[2] + 1 << " " << l.cells[1] + 1 << " "
        << l.cells[0] + 1 << "\"/>\n"
        << "    <Geometry GeometryType=\"ORIGIN_DXDYDZ\">\n"
        << "     <DataItem Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">0 0 0</DataItem>\n"
        << "     <DataItem Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">" << l.spacing << " "
        << l.spacing << " " << l.spacing << "</DataItem>\n    </Geometry>\n";
      first = false;
    }
    const Index3 n = points(l.cells, l.centring);
    const bool bytes = l.type == GridOutput::Type::UInt8;
    x << "    <Attribute Name=\"" << l.name << "\" AttributeType=\"Scalar\" Center=\""
      << (l.centring == GridOutput::Centring::Node ? "Node" : "Cell") << "\"><DataItem Dimensions=\"" << n[2] << " "
      << n[1] << " " << n[0] << "\" NumberType=\"" << (bytes ? "UChar" : "Float") << "\" Precision=\""
      << (bytes ? 1 : 8) << "\" Format=\"HDF\">" << xml_escape(f.file) << ":/" << l.group << "/" << l.name
      << "</DataItem></Attribute>\n";
  }
  return x.str();
}

std::vector<std::string> FrameWriter::files(int frame) const {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%05d.h5", frame);
  std::vector<std::string> out{name, scene_.name + ".xmf"};
  std::set<std::string> series;
  for (const Record& f : frames_)
    for (const Lattice& l : f.fields) series.insert(l.series);
  for (const auto& s : series) out.push_back(scene_.name + "_" + s + ".xmf");
  return out;
}

// One line per frame, tab-separated: frame, time, particles, file, the
// attributes (comma-separated), the fields (';'-separated, each
// series|group|name|centring|type|nx|ny|nz|spacing). The names are the
// stages' identifiers and the portable scene name: none holds a separator.
std::string FrameWriter::records() const {
  std::ostringstream s;
  s.precision(17);
  for (const Record& r : frames_) {
    s << r.frame << '\t' << r.time << '\t' << r.particles << '\t' << r.file << '\t';
    for (size_t a = 0; a < r.attributes.size(); ++a) s << (a ? "," : "") << r.attributes[a];
    s << '\t';
    for (size_t n = 0; n < r.fields.size(); ++n) {
      const Lattice& l = r.fields[n];
      s << (n ? ";" : "") << l.series << '|' << l.group << '|' << l.name << '|' << static_cast<int>(l.centring) << '|'
        << static_cast<int>(l.type) << '|' << l.cells[0] << '|' << l.cells[1] << '|' << l.cells[2] << '|' << l.spacing;
    }
    s << '\n';
  }
  return s.str();
}

namespace {
std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  if (s.empty()) return out;
  std::string item;
  std::istringstream in(s);
  while (std::getline(in, item, sep)) out.push_back(item);
  if (s.back() == sep) out.emplace_back();
  return out;
}
}  // namespace

void FrameWriter::resume(const std::string& records) {
  frames_.clear();
  std::istringstream in(records);
  for (std::string line; std::getline(in, line);) {
    const std::vector<std::string> f = split(line, '\t');
    if (f.size() != 6) throw std::runtime_error("frame record '" + line + "': expected 6 tab-separated fields");
    Record r;
    r.frame = std::stoi(f[0]);
    r.time = std::stod(f[1]);
    r.particles = std::stoll(f[2]);
    r.file = f[3];
    r.attributes = split(f[4], ',');
    for (const std::string& l : split(f[5], ';')) {
      const std::vector<std::string> p = split(l, '|');
      if (p.size() != 9) throw std::runtime_error("field record '" + l + "': expected 9 '|'-separated items");
      r.fields.push_back({p[0], p[1], p[2], static_cast<GridOutput::Centring>(std::stoi(p[3])),
                          static_cast<GridOutput::Type>(std::stoi(p[4])),
                          Index3{std::stoi(p[5]), std::stoi(p[6]), std::stoi(p[7])}, std::stod(p[8])});
    }
    frames_.push_back(std::move(r));
  }
}

void FrameWriter::write_xdmf() const {
  // The particles' series, then one per grid series: a temporal collection
  // of the frames that have it.
  std::set<std::string> series;
  for (const Record& f : frames_)
    for (const Lattice& l : f.fields) series.insert(l.series);
  auto file = [&](const std::string& suffix, const std::string& which) {
    std::ostringstream x;
    x.precision(17);
    x << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n"
      << "  <Information Name=\"pipeline\" Value=\"" << xml_escape(pipeline_) << "\"/>\n"
      << "  <Grid Name=\"" << xml_escape(scene_.name + (which.empty() ? "_particles" : "_" + which))
      << "\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
    for (const Record& f : frames_) {
      const std::string body = which.empty() ? xdmf_particles(f) : xdmf_lattice(f, which);
      if (body.empty()) continue;
      x << "   <Grid Name=\"frame_" << f.frame << "\" GridType=\"Uniform\">\n"
        << "    <Time Value=\"" << f.time << "\"/>\n"
        << body << "   </Grid>\n";
    }
    x << "  </Grid>\n </Domain>\n</Xdmf>\n";
    write_atomically(folder_ + "/" + scene_.name + suffix + ".xmf", x.str());
  };
  file("", "");
  for (const auto& s : series) file("_" + s, s);
}

}  // namespace ghostflip::io
