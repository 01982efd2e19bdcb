#include "src/io/output.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "src/io/view_state.hpp"

namespace ghostflip::io {

std::string format_seconds(double s) {
  char b[32];
  if (s < 120)
    std::snprintf(b, sizeof b, "%.0fs", s);
  else
    std::snprintf(b, sizeof b, "%dm%02ds", static_cast<int>(s) / 60, static_cast<int>(s) % 60);
  return b;
}

namespace {
/// The substeps in a checkpoint's name (checkpoint_<steps>.h5).
long long checkpoint_steps(const std::string& name) {
  return std::stoll(name.substr(11, name.size() - 14));
}
}  // namespace

Output::Output(const scene::Scene& scene, const Decomposition& dec, const sim::Simulation& sim,
               const CheckpointHeader* resume)
    : scene_(scene),
      dec_(dec),
      first_frame_(resume ? resume->frame : 0),
      stats_path_(scene.output.folder + "/stats.csv") {
  const std::string pipeline = sim.pipeline();
  // The imbalance columns are the split's, not the fluid's: max / mean over the ranks.
  header_ =
      "frame,time,substeps,particles,total_mass,kinetic_energy,com_x,com_y,com_z,max_speed,wall_seconds,"
      "imbalance_particles,imbalance_cells";
  for (const auto& st : sim.stages())
    for (const stage::Column& c : st->columns()) header_ += "," + c.name;
  {
    // The folder, and what an earlier run wrote there removed (its manifest
    // says what; nothing else is touched), before any writer starts.
    int ok = 1;
    std::string err;
    if (dec.rank() == 0) {
      try {
        std::filesystem::create_directories(scene.output.folder);
        manifest_ = std::make_unique<Manifest>(scene.output.folder);
        if (resume) {
          // The run goes on: its files stay, but the checkpoints after the
          // one it goes on from describe a future it now replaces (a later
          // --restart of the folder would otherwise pick one of them).
          manifest_->resume();
          for (const std::string& c : list_checkpoints(scene.output.folder))
            if (checkpoint_steps(c) > resume->steps) {
              manifest_->remove(c);
              std::printf("  removed %s (after the checkpoint this run goes on from)\n", c.c_str());
            }
        } else {
          const std::vector<std::string> removed = manifest_->clean_previous();
          if (!removed.empty())
            std::printf("  removed %zu files an earlier run wrote in %s (its %s)\n", removed.size(),
                        scene.output.folder.c_str(), Manifest::kName);
        }
      } catch (const std::exception& e) {
        ok = 0;
        err = e.what();
      }
    }
    if (!dec.broadcast(ok))
      throw std::runtime_error("cannot prepare the output folder " + scene.output.folder + ": " + err);
  }
  if (scene.output.frames) {
    frames_ = std::make_unique<FrameWriter>(scene, dec, pipeline);  // creates the folder
#ifdef GHOSTFLIP_OPENVDB
    // The scene refuses output.vdb in a build without OpenVDB.
    if (scene.output.vdb)
      vdb_ = std::make_unique<VdbWriter>(scene.output.folder, dec, scene.grid.dx, pipeline, scene.resolved);
#endif
    for (const auto& st : sim.stages())
      for (const stage::MeshOutput& m : st->meshes())
        meshes_.push_back(std::make_unique<MeshWriter>(scene.output.folder, m.series, dec, pipeline));
    if (resume) {
      frames_->resume(resume->frame_records);
      for (const auto& m : meshes_)
        for (const auto& [series, records] : resume->mesh_records)
          if (series == m->series()) m->resume(records);
    }
  }
  int ok = 1;
  std::string err;
  if (dec.rank() == 0) {
    try {
      std::filesystem::create_directories(scene.output.folder);
      manifest_->add("stats.csv");
      if (frames_) {
        // The ParaView view of the run (paraview --state, scripts/view).
        const bool surface =
            std::any_of(meshes_.begin(), meshes_.end(), [](auto& m) { return m->series() == "surface"; });
        manifest_->add(view_state_name(scene.name));
        write_atomically(scene.output.folder + "/" + view_state_name(scene.name),
                         view_state(view_sources(scene, surface)));
      }
      std::string text = "# " + scene.name + ": pipeline: " + pipeline + "\n" + header_ + "\n";
      if (resume) {
        // The rows up to the checkpoint's frame; later ones are computed again.
        std::ifstream in(stats_path_);
        int line_no = 0;
        for (std::string line; std::getline(in, line); ++line_no) {
          if (line_no < 2 || line.empty() || line[0] == '#') continue;
          if (std::stoll(line.substr(0, line.find(','))) <= resume->frame) text += line + "\n";
        }
      }
      write_atomically(stats_path_, text);
    } catch (const std::exception& e) {
      ok = 0;
      err = e.what();
    }
  }
  if (!dec.broadcast(ok))
    throw std::runtime_error("cannot prepare the output folder " + scene.output.folder + ": " + err);
}

void Output::frame(sim::Simulation& sim, int frame, int frames, long long substeps, double wall, double elapsed) {
  if (frames_) {
    // The per-frame stages first: the surface's level set may go into the HDF5 file.
    sim.frame();
    const double t = sim.time();
    frames_->write(sim, frame, t);
#ifdef GHOSTFLIP_OPENVDB
    if (vdb_) vdb_->write(sim, frame, t);
#endif
    size_t m = 0;
    for (const auto& st : sim.stages())
      for (const stage::MeshOutput& mesh : st->meshes()) meshes_[m++]->write(mesh.piece, frame, t);
  }
  const sim::StepStats st = sim.stats();
  std::vector<std::vector<double>> values;
  for (const auto& s : sim.stages()) values.push_back(s->values(sim.state()));
  const decomposition::Imbalance imbalance = sim.imbalance();
  if (dec_.rank() != 0) return;
  if (frames_) {
    manifest_->add(frames_->files(frame));
#ifdef GHOSTFLIP_OPENVDB
    if (vdb_) manifest_->add(VdbWriter::file_name(frame));
#endif
    for (const auto& m : meshes_) manifest_->add(m->files(frame));
  }
  char b[512];
  std::snprintf(b, sizeof b, "%d,%.9g,%lld,%lld,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.4g,%.6g,%.6g", frame, sim.time(),
                substeps, st.particles, st.total_mass, st.kinetic_energy, st.com.x, st.com.y, st.com.z, st.max_speed,
                wall, imbalance.particles, imbalance.liquid_cells);
  std::string row = b;
  for (const auto& v : values)
    for (const double x : v) {
      std::snprintf(b, sizeof b, ",%.17g", x);
      row += b;
    }
  std::ofstream f(stats_path_, std::ios::app);
  f << row << "\n";
  f.flush();
  if (!f) throw std::runtime_error("cannot write " + stats_path_);
  if (frame > 0) progress(sim, st, values, imbalance, frame, frames, substeps, wall, elapsed);
}

std::string Output::checkpoint(sim::Simulation& sim, int frame, long long substeps) {
  core::Phase ph(checkpoint_event_);
  CheckpointHeader h;
  h.scene_file = scene_.file;
  h.scene_text = scene_.text;
  h.overrides = scene_.overrides;
  h.pipeline = sim.pipeline();
  h.petsc_options = petsc_options_;
  h.frame = frame;
  h.frame_substeps = substeps;
  if (frames_) h.frame_records = frames_->records();
  // The mesh series live on rank 0; every rank writes the same attributes.
  for (const auto& m : meshes_) {
    const std::string mine = dec_.rank() == 0 ? m->records() : std::string();
    const std::vector<char> all = dec_.allgather(std::vector<char>(mine.begin(), mine.end()));
    h.mesh_records.emplace_back(m->series(), std::string(all.begin(), all.end()));
  }
  const std::string name = checkpoint_name(sim.steps()), path = scene_.output.folder + "/" + name;
  write_checkpoint(path, sim, h);
  int ok = 1;
  std::string err;
  if (dec_.rank() == 0) {
    try {
      manifest_->add(name);
      std::vector<std::string> all = list_checkpoints(scene_.output.folder);
      for (size_t k = 0; k + static_cast<size_t>(scene_.output.checkpoint_keep) < all.size(); ++k)
        manifest_->remove(all[k]);
    } catch (const std::exception& e) {
      ok = 0;
      err = e.what();
    }
  }
  if (!dec_.broadcast(ok))
    throw std::runtime_error("cannot update the checkpoints in " + scene_.output.folder + ": " + err);
  return path;
}

void Output::progress(const sim::Simulation& sim, const sim::StepStats& st,
                      const std::vector<std::vector<double>>& values, const decomposition::Imbalance& imbalance,
                      int frame, int frames, long long substeps, double wall, double elapsed) const {
  // The frame's line, with the stages' headline columns, then one line per
  // stage that labels other columns.
  char b[512];
  std::snprintf(b, sizeof b,
                "frame %4d/%d  t=%.4f  substeps=%lld  particles=%lld  mass=%.9g  KE=%.5g  com=(%.4f,%.4f,%.4f)  "
                "max_speed=%.4g",
                frame, frames, sim.time(), substeps, st.particles, st.total_mass, st.kinetic_energy, st.com.x, st.com.y,
                st.com.z, st.max_speed);
  std::string line = b, stage_lines;
  for (size_t n = 0; n < sim.stages().size(); ++n) {
    const stage::Stage& s = *sim.stages()[n];
    if (s.when() == stage::Stage::When::Frame && !frames_) continue;  // not run without frames
    const std::vector<stage::Column> cols = s.columns();
    std::string own;
    for (size_t c = 0; c < cols.size(); ++c) {
      if (cols[c].label.empty()) continue;
      std::snprintf(b, sizeof b, "%s%s=%.*g%s%s", cols[c].headline ? "  " : " ", cols[c].label.c_str(), cols[c].digits,
                    values[n][c], cols[c].unit.empty() ? "" : " ", cols[c].unit.c_str());
      (cols[c].headline ? line : own) += b;
    }
    const std::string note = s.note();
    if (!note.empty()) own += "  (" + note + ")";
    if (!own.empty()) stage_lines += "           " + s.name() + ":" + own + "\n";
  }
  if (dec_.size() > 1) {
    // max / mean of the particles and of the liquid cells over the ranks
    std::snprintf(b, sizeof b, "  imbalance=%.2f/%.2f", imbalance.particles, imbalance.liquid_cells);
    line += b;
  }
  const double eta = elapsed / (frame - first_frame_) * (frames - frame);
  std::snprintf(b, sizeof b, "  wall=%.2fs  ETA %s\n", wall, format_seconds(eta).c_str());
  std::fputs((line + b + stage_lines).c_str(), stdout);
  std::fflush(stdout);
}

}  // namespace ghostflip::io
