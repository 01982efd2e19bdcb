#include "src/io/surface_writer.hpp"

#include <vtkFieldData.h>
#include <vtkNew.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkStringArray.h>
#include <vtkXMLPolyDataWriter.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "src/core/events.hpp"

namespace fs = std::filesystem;

namespace ghostflip {
namespace {

/// Writes text to path through path.tmp and a rename.
void write_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream o(tmp);
    o << text;
    if (!o) throw std::runtime_error("cannot write " + tmp);
  }
  fs::rename(tmp, path);
}

}  // namespace

SurfaceWriter::SurfaceWriter(const Scene& scene, const Decomposition& dec, const std::string& pipeline)
    : dec_(dec), folder_(scene.output_folder), pipeline_(pipeline) {
  // As an XML comment: "--" may not appear inside one.
  for (size_t at = pipeline_.find("--"); at != std::string::npos; at = pipeline_.find("--"))
    pipeline_.replace(at, 2, "- ");
  int ok = 1;
  std::string err;
  if (dec.rank() == 0) {
    try {
      fs::create_directories(folder_ + "/surface");
      for (const auto& e : fs::directory_iterator(folder_)) {
        const std::string n = e.path().filename().string();
        if (n.rfind("surface_", 0) == 0 || n == "surface.pvd" || n == "surface.pvd.tmp") fs::remove(e.path());
      }
      for (const auto& e : fs::directory_iterator(folder_ + "/surface"))
        if (e.path().filename().string().rfind("surface_", 0) == 0) fs::remove(e.path());
    } catch (const std::exception& e) {
      ok = 0;
      err = e.what();
    }
  }
  if (!dec.broadcast(ok)) throw std::runtime_error("cannot prepare the surface output in " + folder_ + ": " + err);
}

void SurfaceWriter::write(const SurfaceStage& surface, int frame, double t) {
  Phase ph(Events::get().surface_write);
  char base[64];
  std::snprintf(base, sizeof base, "surface_%05d", frame);
  auto piece_name = [&](int r) {
    char b[96];
    std::snprintf(b, sizeof b, "surface/%s_%d.vtp", base, r);
    return std::string(b);
  };
  // The piece with the pipeline as field data (a shallow copy: the stage's
  // mesh stays as it is).
  vtkNew<vtkPolyData> piece;
  piece->ShallowCopy(surface.mesh());
  vtkNew<vtkFieldData> fd;
  vtkNew<vtkStringArray> pipe;
  pipe->SetName("pipeline");
  pipe->InsertNextValue(pipeline_);
  fd->AddArray(pipe);
  piece->SetFieldData(fd);
  vtkNew<vtkXMLPolyDataWriter> w;
  w->SetInputData(piece);
  w->SetFileName((folder_ + "/" + piece_name(dec_.rank())).c_str());
  w->SetDataModeToAppended();
  w->EncodeAppendedDataOff();  // raw binary, zlib-compressed (VTK's default compressor)
  const long long failed = dec_.sum(static_cast<long long>(w->Write() == 1 ? 0 : 1));
  if (failed > 0)
    throw std::runtime_error("cannot write the surface pieces of frame " + std::to_string(frame) + " in " + folder_ +
                             "/surface (" + std::to_string(failed) + " ranks failed)");
  // Every piece is complete: rank 0 writes the summary, then the series.
  int ok = 1;
  std::string err;
  const std::string pvtp = std::string(base) + ".pvtp";
  if (dec_.rank() == 0) {
    try {
      std::ostringstream x;
      x << "<?xml version=\"1.0\"?>\n<!-- pipeline: " << pipeline_ << " -->\n"
        << "<VTKFile type=\"PPolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
        << "  <PPolyData GhostLevel=\"0\">\n    <PPoints>\n"
        << "      <PDataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\"/>\n    </PPoints>\n";
      for (int r = 0; r < dec_.size(); ++r) x << "    <Piece Source=\"" << piece_name(r) << "\"/>\n";
      x << "  </PPolyData>\n</VTKFile>\n";
      write_atomically(folder_ + "/" + pvtp, x.str());
      frames_.emplace_back(t, pvtp);
      std::ostringstream s;
      s.precision(17);
      s << "<?xml version=\"1.0\"?>\n<!-- pipeline: " << pipeline_ << " -->\n"
        << "<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n";
      for (const auto& [time, file] : frames_)
        s << "    <DataSet timestep=\"" << time << "\" part=\"0\" file=\"" << file << "\"/>\n";
      s << "  </Collection>\n</VTKFile>\n";
      write_atomically(folder_ + "/surface.pvd", s.str());
    } catch (const std::exception& e) {
      ok = 0;
      err = e.what();
    }
  }
  if (!dec_.broadcast(ok)) throw std::runtime_error("cannot write the surface series in " + folder_ + ": " + err);
}

}  // namespace ghostflip
