#include "src/io/mesh_writer.hpp"

#include <cctype>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include "src/core/log.hpp"
#include "src/core/module.hpp"
#include "src/io/files.hpp"
#include "src/io/vtk_piece.hpp"

// Weak: defined where the VTK module's objects are linked in (the tests),
// null in the executable, which loads the module instead (surface/factory.hpp).
#pragma weak ghostflip_vtk_write_piece

namespace fs = std::filesystem;

namespace ghostflip::io {

MeshWriter::MeshWriter(const std::string& folder, const std::string& series, const Decomposition& dec,
                       const std::string& pipeline)
    : dec_(dec),
      folder_(folder),
      series_(series),
      pipeline_(pipeline),
      event_(("gf" + std::string(1, static_cast<char>(std::toupper(series[0]))) + series.substr(1) + "Write").c_str()) {
  // As an XML comment: "--" may not appear inside one.
  for (size_t at = pipeline_.find("--"); at != std::string::npos; at = pipeline_.find("--"))
    pipeline_.replace(at, 2, "- ");
  int ok = 1;
  std::string err;
  if (dec.rank() == 0) {
    try {
      fs::create_directories(folder_ + "/" + series_);
    } catch (const std::exception& e) {
      ok = 0;
      err = e.what();
    }
  }
  if (!dec.broadcast(ok))
    throw std::runtime_error("cannot prepare the " + series_ + " output in " + folder_ + ": " + err);
}

std::string MeshWriter::piece_name(int frame, int rank) const {
  char b[64];
  std::snprintf(b, sizeof b, "_%05d_%d.vtp", frame, rank);
  return series_ + "/" + series_ + b;
}

void MeshWriter::write(vtkPolyData* mesh, int frame, double t) {
  core::Phase ph(event_);
  auto* write_piece = &ghostflip_vtk_write_piece;
  if (!write_piece)
    write_piece = core::module_symbol<decltype(&ghostflip_vtk_write_piece)>(
        "ghostflip_vtk", "ghostflip_vtk_write_piece", "the " + series_ + " mesh series");
  const std::string path = folder_ + "/" + piece_name(frame, dec_.rank());
  const long long failed = dec_.sum(static_cast<long long>(write_piece(mesh, pipeline_.c_str(), path.c_str()) ? 0 : 1));
  if (failed > 0)
    throw std::runtime_error("cannot write the " + series_ + " pieces of frame " + std::to_string(frame) + " in " +
                             folder_ + "/" + series_ + " (" + std::to_string(failed) + " ranks failed)");
  // Every piece is complete: rank 0 writes the summary, then the series.
  int ok = 1;
  std::string err;
  char base[64];
  std::snprintf(base, sizeof base, "_%05d.pvtp", frame);
  const std::string pvtp = series_ + base;
  if (dec_.rank() == 0) {
    try {
      std::ostringstream x;
      x << "<?xml version=\"1.0\"?>\n<!-- pipeline: " << pipeline_ << " -->\n"
        << "<VTKFile type=\"PPolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
        << "  <PPolyData GhostLevel=\"0\">\n    <PPoints>\n"
        << "      <PDataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\"/>\n    </PPoints>\n";
      for (int r = 0; r < dec_.size(); ++r) x << "    <Piece Source=\"" << xml_escape(piece_name(frame, r)) << "\"/>\n";
      x << "  </PPolyData>\n</VTKFile>\n";
      write_atomically(folder_ + "/" + pvtp, x.str());
      frames_.emplace_back(t, pvtp);
      std::ostringstream s;
      s.precision(17);
      s << "<?xml version=\"1.0\"?>\n<!-- pipeline: " << pipeline_ << " -->\n"
        << "<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n";
      for (const auto& [time, file] : frames_)
        s << "    <DataSet timestep=\"" << time << "\" part=\"0\" file=\"" << xml_escape(file) << "\"/>\n";
      s << "  </Collection>\n</VTKFile>\n";
      write_atomically(folder_ + "/" + series_ + ".pvd", s.str());
    } catch (const std::exception& e) {
      ok = 0;
      err = e.what();
    }
  }
  if (!dec_.broadcast(ok))
    throw std::runtime_error("cannot write the " + series_ + " series in " + folder_ + ": " + err);
}

std::string MeshWriter::records() const {
  std::ostringstream s;
  s.precision(17);
  for (const auto& [time, file] : frames_) s << time << '\t' << file << '\n';
  return s.str();
}

void MeshWriter::resume(const std::string& records) {
  frames_.clear();
  std::istringstream in(records);
  for (std::string line; std::getline(in, line);) {
    const size_t tab = line.find('\t');
    if (tab == std::string::npos) throw std::runtime_error("mesh record '" + line + "': expected time<TAB>file");
    frames_.emplace_back(std::stod(line.substr(0, tab)), line.substr(tab + 1));
  }
}

std::vector<std::string> MeshWriter::files(int frame) const {
  char base[64];
  std::snprintf(base, sizeof base, "_%05d.pvtp", frame);
  std::vector<std::string> out{series_ + "/", series_ + ".pvd", series_ + base};
  for (int r = 0; r < dec_.size(); ++r) out.push_back(piece_name(frame, r));
  return out;
}

}  // namespace ghostflip::io
