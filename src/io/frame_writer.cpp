#include "src/io/frame_writer.hpp"

#include <hdf5.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "src/core/events.hpp"

namespace fs = std::filesystem;

namespace ghostflip {
namespace {

void h5check(herr_t e, const char* what) {
  if (e < 0) throw std::runtime_error(std::string("HDF5 call failed: ") + what);
}
hid_t h5id(hid_t id, const char* what) {
  if (id < 0) throw std::runtime_error(std::string("HDF5 call failed: ") + what);
  return id;
}

/// Collective write of a 1D or 2D (n x width) dataset, each rank writing rows
/// [offset, offset + count).
template <class T>
void write_rows(hid_t group, const char* name, hid_t type, const T* data, long long count, long long offset,
                long long total, int width, hid_t xfer) {
  hsize_t dims[2] = {static_cast<hsize_t>(total), static_cast<hsize_t>(width)};
  const int rank = width == 1 ? 1 : 2;
  hid_t fspace = h5id(H5Screate_simple(rank, dims, nullptr), "H5Screate_simple");
  hid_t dset = h5id(H5Dcreate2(group, name, type, fspace, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), name);
  hsize_t start[2] = {static_cast<hsize_t>(offset), 0},
          cnt[2] = {static_cast<hsize_t>(count), static_cast<hsize_t>(width)};
  hid_t mspace = h5id(H5Screate_simple(rank, cnt, nullptr), "H5Screate_simple");
  if (count > 0) {
    h5check(H5Sselect_hyperslab(fspace, H5S_SELECT_SET, start, nullptr, cnt, nullptr), "select");
  } else {
    H5Sselect_none(fspace);
    H5Sselect_none(mspace);
  }
  h5check(H5Dwrite(dset, type, mspace, fspace, xfer, data), name);
  H5Sclose(mspace);
  H5Sclose(fspace);
  H5Dclose(dset);
}

void write_attr_double(hid_t obj, const char* name, double v) {
  hid_t sp = H5Screate(H5S_SCALAR);
  hid_t a = H5Acreate2(obj, name, H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(a, H5T_NATIVE_DOUBLE, &v);
  H5Aclose(a);
  H5Sclose(sp);
}
void write_attr_string(hid_t obj, const char* name, const std::string& v) {
  hid_t sp = H5Screate(H5S_SCALAR);
  hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, v.size() + 1);
  hid_t a = H5Acreate2(obj, name, t, sp, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(a, t, v.c_str());
  H5Aclose(a);
  H5Tclose(t);
  H5Sclose(sp);
}

/// Collective write of a rank's box o of an n[0] x n[1] x n[2] grid as a
/// (nz, ny, nx) dataset.
template <class T>
void write_box(hid_t group, const char* name, hid_t type, const Index3& n, const Box3i& o, const std::vector<T>& owned,
               hid_t xfer) {
  hsize_t dims[3] = {hsize_t(n[2]), hsize_t(n[1]), hsize_t(n[0])};
  hsize_t start[3] = {hsize_t(o.lo[2]), hsize_t(o.lo[1]), hsize_t(o.lo[0])};
  hsize_t cnt[3] = {hsize_t(o.extent(2)), hsize_t(o.extent(1)), hsize_t(o.extent(0))};
  hid_t fspace = h5id(H5Screate_simple(3, dims, nullptr), "H5Screate_simple");
  hid_t dset = h5id(H5Dcreate2(group, name, type, fspace, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), name);
  hid_t mspace = h5id(H5Screate_simple(3, cnt, nullptr), "H5Screate_simple");
  h5check(H5Sselect_hyperslab(fspace, H5S_SELECT_SET, start, nullptr, cnt, nullptr), "select");
  h5check(H5Dwrite(dset, type, mspace, fspace, xfer, owned.data()), name);
  H5Sclose(mspace);
  H5Sclose(fspace);
  H5Dclose(dset);
}
/// The owned part of a cell field.
template <class T>
void write_cells(hid_t group, const char* name, hid_t type, const Decomposition& dec, const std::vector<T>& owned,
                 hid_t xfer) {
  write_box(group, name, type, dec.geometry().cells, dec.owned(Stagger::Cell), owned, xfer);
}

template <class T>
std::vector<T> owned_values(const Field& f, const Decomposition& dec) {
  std::vector<T> out;
  out.reserve(static_cast<size_t>(dec.owned(Stagger::Cell).volume()));
  for_each(dec.owned(Stagger::Cell), [&](int i, int j, int k) { out.push_back(static_cast<T>(f(i, j, k))); });
  return out;
}

}  // namespace

const char* FrameWriter::stats_header() {
  return "frame,time,substeps,particles,total_mass,kinetic_energy,com_x,com_y,com_z,max_speed,pressure_iterations,"
         "wall_seconds";
}

FrameWriter::FrameWriter(const Scene& scene, const Decomposition& dec, const std::vector<std::string>& extra_columns,
                         const std::string& pipeline)
    : scene_(scene), dec_(dec), folder_(scene.output_folder), pipeline_(pipeline) {
  int ok = 1;
  std::string err;
  if (dec.rank() == 0) {
    try {
      fs::create_directories(folder_);
      for (const auto& e : fs::directory_iterator(folder_)) {
        const std::string n = e.path().filename().string();
        const bool ours = (n.rfind("frame_", 0) == 0 && (n.ends_with(".h5") || n.ends_with(".h5.tmp"))) ||
                          n.ends_with(".xmf") || n == "stats.csv" || n == "stats.csv.tmp";
        if (ours) fs::remove(e.path());
      }
      std::ofstream csv(folder_ + "/stats.csv");
      csv << "# " << scene.name << ": pipeline: " << pipeline << "\n";
      csv << stats_header();
      for (const auto& c : extra_columns) csv << "," << c;
      csv << "\n";
    } catch (const std::exception& e) {
      ok = 0;
      err = e.what();
    }
  }
  if (!dec.broadcast(ok)) throw std::runtime_error("cannot prepare the output folder " + folder_ + ": " + err);
}

void FrameWriter::append_stats(const std::string& row) {
  if (dec_.rank() != 0) return;
  std::ofstream f(folder_ + "/stats.csv", std::ios::app);
  f << row << "\n";
  f.flush();
  if (!f) throw std::runtime_error("cannot write " + folder_ + "/stats.csv");
}

void FrameWriter::write(const Simulation& sim, int frame, double t) {
  Phase ph(Events::get().output);
  const Particles& p = sim.particles();
  char name[64];
  std::snprintf(name, sizeof name, "frame_%05d.h5", frame);
  const std::string final_path = folder_ + "/" + name, tmp_path = final_path + ".tmp";

  hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  h5check(H5Pset_fapl_mpio(fapl, dec_.comm(), MPI_INFO_NULL), "H5Pset_fapl_mpio");
  hid_t file = h5id(H5Fcreate(tmp_path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl), tmp_path.c_str());
  H5Pclose(fapl);
  hid_t xfer = H5Pcreate(H5P_DATASET_XFER);
  h5check(H5Pset_dxpl_mpio(xfer, H5FD_MPIO_COLLECTIVE), "H5Pset_dxpl_mpio");

  write_attr_double(file, "time", t);
  write_attr_double(file, "frame", frame);
  write_attr_string(file, "scene", scene_.resolved);
  write_attr_string(file, "pipeline", pipeline_);

  const long long count = static_cast<long long>(p.size());
  const long long offset = dec_.exscan(count), total = dec_.sum(count);
  hid_t g = h5id(H5Gcreate2(file, "particles", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), "particles");
  static_assert(sizeof(Vec3) == 3 * sizeof(double));
  write_rows(g, "position", H5T_NATIVE_DOUBLE, reinterpret_cast<const double*>(p.position.data()), count, offset, total,
             3, xfer);
  write_rows(g, "velocity", H5T_NATIVE_DOUBLE, reinterpret_cast<const double*>(p.velocity.data()), count, offset, total,
             3, xfer);
  write_rows(g, "mass", H5T_NATIVE_DOUBLE, p.mass.data(), count, offset, total, 1, xfer);
  write_rows(g, "id", H5T_NATIVE_INT64, p.id.data(), count, offset, total, 1, xfer);
  std::vector<int> owner(p.size(), dec_.rank());
  write_rows(g, "rank", H5T_NATIVE_INT, owner.data(), count, offset, total, 1, xfer);
  for (size_t a = 0; a < p.attribute_count(); ++a)
    if (p.attribute_output(a))
      write_rows(g, p.attribute_name(a).c_str(), H5T_NATIVE_DOUBLE, p.attribute(a).data(), count, offset, total, 1,
                 xfer);
  H5Gclose(g);

  const bool grid = scene_.grid_pressure || scene_.grid_divergence || scene_.grid_liquid;
  if (grid) {
    hid_t gg = h5id(H5Gcreate2(file, "grid", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), "grid");
    Field tmp = dec_.make_field(Stagger::Cell, 0.0);
    if (scene_.grid_pressure) {
      sim.pressure_field(tmp);
      write_cells(gg, "pressure", H5T_NATIVE_DOUBLE, dec_, owned_values<double>(tmp, dec_), xfer);
    }
    if (scene_.grid_divergence) {
      sim.divergence_field(tmp);
      write_cells(gg, "divergence", H5T_NATIVE_DOUBLE, dec_, owned_values<double>(tmp, dec_), xfer);
    }
    if (scene_.grid_liquid) {
      std::vector<unsigned char> liq;
      const Field& phi = sim.liquid_phi();
      for_each(dec_.owned(Stagger::Cell), [&](int i, int j, int k) { liq.push_back(phi(i, j, k) < 0 ? 1 : 0); });
      write_cells(gg, "liquid", H5T_NATIVE_UCHAR, dec_, liq, xfer);
    }
    H5Gclose(gg);
  }
  const bool level_set = sim.surface() && scene_.surface_params.write_level_set;
  if (level_set) {
    // The surface grid's nodes: (nz+1, ny+1, nx+1) values, each from its owner.
    const NodeGrid& ng = sim.surface()->grid();
    const Field& phi = sim.surface()->level_set();
    std::vector<double> v;
    v.reserve(static_cast<size_t>(ng.owned().volume()));
    for_each(ng.owned(), [&](int i, int j, int k) { v.push_back(phi(i, j, k)); });
    const Index3 nodes{ng.cells()[0] + 1, ng.cells()[1] + 1, ng.cells()[2] + 1};
    hid_t gs = h5id(H5Gcreate2(file, "surface", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), "surface");
    write_attr_double(gs, "spacing", ng.spacing());
    write_box(gs, "phi", H5T_NATIVE_DOUBLE, nodes, ng.owned(), v, xfer);
    H5Gclose(gs);
  }
  H5Pclose(xfer);
  h5check(H5Fclose(file), "H5Fclose");

  int ok = 1;
  if (dec_.rank() == 0) {
    std::error_code ec;
    fs::rename(tmp_path, final_path, ec);
    ok = !ec;
  }
  if (!dec_.broadcast(ok)) throw std::runtime_error("cannot rename " + tmp_path);
  frames_.push_back({frame, t, total, name, grid, level_set});
  if (level_set) {
    surface_nodes_ = sim.surface()->grid().cells();
    surface_h_ = sim.surface()->grid().spacing();
  }
  attributes_.clear();
  for (size_t a = 0; a < p.attribute_count(); ++a)
    if (p.attribute_output(a)) attributes_.push_back(p.attribute_name(a));
  if (dec_.rank() == 0) write_xdmf();
}

void FrameWriter::write_xdmf() const {
  // Particles: a temporal collection of Polyvertex grids; grid fields: a
  // temporal collection of 3DCoRectMesh grids with cell attributes.
  const Index3& n = scene_.grid.cells;
  const double dx = scene_.grid.dx;
  enum Part { ParticlePart, GridPart, LevelSetPart };
  auto write_file = [&](const std::string& path, Part part) {
    const bool grid_part = part != ParticlePart;
    std::ostringstream x;
    x.precision(17);
    std::string pipe = pipeline_;  // as an XML attribute value
    for (const auto& [c, e] :
         {std::pair<char, const char*>{'&', "&amp;"}, {'"', "&quot;"}, {'<', "&lt;"}, {'>', "&gt;"}})
      for (size_t at = pipe.find(c); at != std::string::npos; at = pipe.find(c, at + std::strlen(e)))
        pipe.replace(at, 1, e);
    x << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n"
      << "  <Information Name=\"pipeline\" Value=\"" << pipe << "\"/>\n"
      << "  <Grid Name=\"" << scene_.name
      << (part == GridPart       ? "_grid"
          : part == LevelSetPart ? "_level_set"
                                 : "_particles")
      << "\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
    for (const auto& f : frames_) {
      if ((part == GridPart && !f.grid) || (part == LevelSetPart && !f.level_set)) continue;
      x << "   <Grid Name=\"frame_" << f.frame << "\" GridType=\"Uniform\">\n"
        << "    <Time Value=\"" << f.time << "\"/>\n";
      if (!grid_part) {
        const long long np = f.particles;
        auto item = [&](const char* path_in, const char* type, int prec, int width) {
          std::ostringstream s;
          s << "<DataItem Dimensions=\"" << np << (width > 1 ? " " + std::to_string(width) : "") << "\" NumberType=\""
            << type << "\" Precision=\"" << prec << "\" Format=\"HDF\">" << f.file << ":/particles/" << path_in
            << "</DataItem>";
          return s.str();
        };
        x << "    <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << np << "\"/>\n"
          << "    <Geometry GeometryType=\"XYZ\">" << item("position", "Float", 8, 3) << "</Geometry>\n"
          << "    <Attribute Name=\"velocity\" AttributeType=\"Vector\" Center=\"Node\">"
          << item("velocity", "Float", 8, 3) << "</Attribute>\n"
          << "    <Attribute Name=\"mass\" AttributeType=\"Scalar\" Center=\"Node\">" << item("mass", "Float", 8, 1)
          << "</Attribute>\n"
          << "    <Attribute Name=\"id\" AttributeType=\"Scalar\" Center=\"Node\">" << item("id", "Int", 8, 1)
          << "</Attribute>\n"
          << "    <Attribute Name=\"rank\" AttributeType=\"Scalar\" Center=\"Node\">" << item("rank", "Int", 4, 1)
          << "</Attribute>\n";
        for (const auto& a : attributes_)
          x << "    <Attribute Name=\"" << a << "\" AttributeType=\"Scalar\" Center=\"Node\">"
            << item(a.c_str(), "Float", 8, 1) << "</Attribute>\n";
      } else if (part == LevelSetPart) {
        const Index3& m = surface_nodes_;
        x << "    <Topology TopologyType=\"3DCoRectMesh\" Dimensions=\"" << m[2] + 1 << " " << m[1] + 1 << " "
          << m[0] + 1 << "\"/>\n"
          << "    <Geometry GeometryType=\"ORIGIN_DXDYDZ\">\n"
          << "     <DataItem Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">0 0 0</DataItem>\n"
          << "     <DataItem Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">" << surface_h_ << " "
          << surface_h_ << " " << surface_h_ << "</DataItem>\n    </Geometry>\n"
          << "    <Attribute Name=\"phi\" AttributeType=\"Scalar\" Center=\"Node\"><DataItem Dimensions=\"" << m[2] + 1
          << " " << m[1] + 1 << " " << m[0] + 1 << "\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << f.file
          << ":/surface/phi</DataItem></Attribute>\n";
      } else {
        x << "    <Topology TopologyType=\"3DCoRectMesh\" Dimensions=\"" << n[2] + 1 << " " << n[1] + 1 << " "
          << n[0] + 1 << "\"/>\n"
          << "    <Geometry GeometryType=\"ORIGIN_DXDYDZ\">\n"
          << "     <DataItem Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">0 0 0</DataItem>\n"
          << "     <DataItem Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">" << dx << " " << dx
          << " " << dx << "</DataItem>\n    </Geometry>\n";
        auto cell_attr = [&](const char* nm, const char* type, int prec) {
          x << "    <Attribute Name=\"" << nm << "\" AttributeType=\"Scalar\" Center=\"Cell\"><DataItem Dimensions=\""
            << n[2] << " " << n[1] << " " << n[0] << "\" NumberType=\"" << type << "\" Precision=\"" << prec
            << "\" Format=\"HDF\">" << f.file << ":/grid/" << nm << "</DataItem></Attribute>\n";
        };
        if (scene_.grid_pressure) cell_attr("pressure", "Float", 8);
        if (scene_.grid_divergence) cell_attr("divergence", "Float", 8);
        if (scene_.grid_liquid) cell_attr("liquid", "UChar", 1);
      }
      x << "   </Grid>\n";
    }
    x << "  </Grid>\n </Domain>\n</Xdmf>\n";
    const std::string tmp = path + ".tmp";
    {
      std::ofstream o(tmp);
      o << x.str();
      if (!o) throw std::runtime_error("cannot write " + tmp);
    }
    fs::rename(tmp, path);
  };
  write_file(folder_ + "/" + scene_.name + ".xmf", ParticlePart);
  if (scene_.grid_pressure || scene_.grid_divergence || scene_.grid_liquid)
    write_file(folder_ + "/" + scene_.name + "_grid.xmf", GridPart);
  if (!frames_.empty() && frames_.back().level_set)
    write_file(folder_ + "/" + scene_.name + "_level_set.xmf", LevelSetPart);
}

}  // namespace ghostflip
