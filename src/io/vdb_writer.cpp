#include "src/io/vdb_writer.hpp"

#include <openvdb/openvdb.h>
#include <openvdb/points/PointConversion.h>
#include <openvdb/tools/SignedFloodFill.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <queue>
#include <stdexcept>
#include <unordered_map>
#include <utility>
#include <vector>

namespace ghostflip::io {

namespace {

/// One particle as it travels to rank 0: float32 as the points grid stores
/// its attributes (what Houdini and Blender read), the id whole.
struct PointRecord {
  float position[3], velocity[3], mass, ghost_mass;
  std::int64_t id;
  std::int32_t thin, pad;
};
static_assert(sizeof(PointRecord) == 48);

/// An interface node of a level set (one with a face neighbour of the
/// other sign) as it travels to rank 0: its lattice index and value.
struct NodeRecord {
  std::int32_t i, j, k;
  float phi;
};
static_assert(sizeof(NodeRecord) == 16);

/// The records as bytes for Decomposition::gather_to_root, written in place.
template <class T, class F>
std::vector<char> packed(size_t count, F&& record) {
  std::vector<char> bytes(count * sizeof(T));
  for (size_t n = 0; n < count; ++n) {
    const T r = record(n);
    std::memcpy(bytes.data() + n * sizeof(T), &r, sizeof(T));
  }
  return bytes;
}

/// Record n of gathered bytes.
template <class T>
T record(const std::vector<char>& bytes, size_t n) {
  T r;
  std::memcpy(&r, bytes.data() + n * sizeof(T), sizeof(T));
  return r;
}

/// The points grid of the gathered particles (PointRecord bytes, released
/// once read: rank 0 holds the frame's particles once, as the grid's
/// attribute arrays). Voxel size dx, positions in m.
openvdb::points::PointDataGrid::Ptr points_grid(std::vector<char>&& bytes, double dx, bool ghost_mass, bool thin) {
  namespace pts = openvdb::points;
  const size_t count = bytes.size() / sizeof(PointRecord);
  std::vector<openvdb::Vec3f> position(count), velocity(count);
  std::vector<float> mass(count), ghost(ghost_mass ? count : 0);
  std::vector<std::int64_t> id(count);
  std::vector<std::int32_t> flag(thin ? count : 0);
  for (size_t n = 0; n < count; ++n) {
    const PointRecord r = record<PointRecord>(bytes, n);
    position[n] = openvdb::Vec3f(r.position[0], r.position[1], r.position[2]);
    velocity[n] = openvdb::Vec3f(r.velocity[0], r.velocity[1], r.velocity[2]);
    mass[n] = r.mass;
    id[n] = r.id;
    if (ghost_mass) ghost[n] = r.ghost_mass;
    if (thin) flag[n] = r.thin;
  }
  bytes = {};
  const openvdb::math::Transform::Ptr transform = openvdb::math::Transform::createLinearTransform(dx);
  const pts::PointAttributeVector<openvdb::Vec3f> positions(position);
  const auto index = openvdb::tools::createPointIndexGrid<openvdb::tools::PointIndexGrid>(positions, *transform);
  // NullCodec: the voxel-relative position as a float, so that a reader gets
  // the position to float32 rounding (Houdini's default codec keeps 16 bits).
  auto grid = pts::createPointDataGrid<pts::NullCodec, pts::PointDataGrid>(*index, positions, *transform);
  grid->setName("points");
  auto add = [&](const char* name, const auto& values) {
    using T = typename std::decay_t<decltype(values)>::value_type;
    pts::appendAttribute<T>(grid->tree(), name);
    pts::populateAttribute<pts::PointDataTree, openvdb::tools::PointIndexTree, pts::PointAttributeVector<T>>(
        grid->tree(), index->tree(), name, pts::PointAttributeVector<T>(values));
  };
  add("v", velocity);  // Houdini's and Blender's name for the velocity
  add("mass", mass);
  add("id", id);
  if (ghost_mass) add("ghost_mass", ghost);
  if (thin) add("thin", flag);
  return grid;
}

/// This rank's seeds of level set `o` for the fast marching: the owned
/// interface nodes (a face neighbour of the other sign; the neighbour may be
/// another rank's: o.held has a layer of theirs) with their values, and the
/// owned liquid nodes on the domain's walls, at -h/2: rank 0 puts +h/2 one
/// node beyond them, so that the level set closes half a node outside the
/// walls (the liquid ends there; a lattice open at the walls would leave
/// the grid's inside running on into the background). Nothing else of the
/// level set is needed: a node off the interface has the sign of every face
/// neighbour, so the band's signs follow from the seeds' along the marching.
std::vector<char> interface_nodes(const stage::GridOutput& o) {
  const core::Box3i& H = o.held;
  const core::Box3i& O = o.owned;
  auto held = [&](int i, int j, int k) {
    return o.values[(static_cast<size_t>(k - H.lo[2]) * H.extent(1) + (j - H.lo[1])) * H.extent(0) + (i - H.lo[0])];
  };
  std::vector<NodeRecord> out;
  for (int k = O.lo[2]; k < O.hi[2]; ++k)
    for (int j = O.lo[1]; j < O.hi[1]; ++j)
      for (int i = O.lo[0]; i < O.hi[0]; ++i) {
        const double phi = held(i, j, k);
        const int nb[6][3] = {{i - 1, j, k}, {i + 1, j, k}, {i, j - 1, k}, {i, j + 1, k}, {i, j, k - 1}, {i, j, k + 1}};
        bool iface = false;
        for (const auto& n : nb)
          iface = iface || (H.contains(n[0], n[1], n[2]) && (held(n[0], n[1], n[2]) < 0) != (phi < 0));
        const bool wall = i == 0 || j == 0 || k == 0 || i == o.cells[0] || j == o.cells[1] || k == o.cells[2];
        if (iface)
          out.push_back({i, j, k, static_cast<float>(phi)});
        else if (wall && phi < 0)
          out.push_back({i, j, k, static_cast<float>(-0.5 * o.spacing)});
      }
  return packed<NodeRecord>(out.size(), [&](size_t n) { return out[n]; });
}

/// The narrow-band level set from its interface nodes on a lattice of
/// `nodes` points per axis (spacing h, node at index * h as in the surface
/// stage's lattice). The interface nodes keep their values (clamped to the
/// band), so the grid's zero crossing is the mesh's. The others within the
/// band get the distance from them by fast marching (the first-order upwind
/// Eikonal update, Sethian 1996) and the sign of the node they were reached
/// from, so that the band holds distances as the tools that read a level
/// set expect: a particle level set is none inside the liquid (Zhu &
/// Bridson's flattens at minus the particle radius) nor where the kernels'
/// reach ends (a constant far value).
openvdb::FloatGrid::Ptr level_set_grid(const std::string& name, const std::vector<char>& seeds,
                                       const core::Index3& nodes, double h, float band) {
  std::vector<NodeRecord> iface(seeds.size() / sizeof(NodeRecord));
  for (size_t n = 0; n < iface.size(); ++n) iface[n] = record<NodeRecord>(seeds, n);
  const float inf = std::numeric_limits<float>::infinity(), hf = static_cast<float>(h);
  // The marching's state in 8^3 blocks, allocated where the band reaches
  // (a hash per node cost 0.4-0.8 s a frame at 128^3 surface nodes).
  struct Node {
    float dist = std::numeric_limits<float>::infinity();  // |value|
    bool inside = false, known = false;
  };
  using Block = std::array<Node, 512>;
  std::unordered_map<std::int64_t, size_t> blocks;
  std::vector<Block> store;
  std::int64_t cached_key = -1;
  size_t cached = 0;
  auto block_of = [&](int i, int j, int k, bool make) -> Block* {
    const std::int64_t b =
        (static_cast<std::int64_t>(k >> 3) << 42) | (static_cast<std::int64_t>(j >> 3) << 21) | (i >> 3);
    if (b != cached_key) {
      const auto it = blocks.find(b);
      if (it == blocks.end()) {
        if (!make) return nullptr;
        store.emplace_back();
        blocks.emplace(b, store.size() - 1);
        cached = store.size() - 1;
      } else {
        cached = it->second;
      }
      cached_key = b;
    }
    return &store[cached];
  };
  auto node = [&](int i, int j, int k) -> Node& {
    return (*block_of(i, j, k, true))[((k & 7) * 8 + (j & 7)) * 8 + (i & 7)];
  };
  auto known_dist = [&](int i, int j, int k) {
    if (i < 0 || j < 0 || k < 0) return inf;
    const Block* b = block_of(i, j, k, false);
    if (!b) return inf;
    const Node& n = (*b)[((k & 7) * 8 + (j & 7)) * 8 + (i & 7)];
    return n.known ? n.dist : inf;
  };
  struct Trial {
    float dist;
    std::int32_t i, j, k;
    bool operator>(const Trial& o) const { return dist > o.dist; }
  };
  std::priority_queue<Trial, std::vector<Trial>, std::greater<Trial>> trial;
  // The Godunov update from the known neighbours, axis by axis.
  auto update = [&](int i, int j, int k) {
    float m[3] = {std::min(known_dist(i - 1, j, k), known_dist(i + 1, j, k)),
                  std::min(known_dist(i, j - 1, k), known_dist(i, j + 1, k)),
                  std::min(known_dist(i, j, k - 1), known_dist(i, j, k + 1))};
    std::sort(m, m + 3);
    float d = m[0] + hf;
    if (d > m[1]) {
      const float s2 = m[0] + m[1];
      d = 0.5f * (s2 + std::sqrt(2 * hf * hf - (m[0] - m[1]) * (m[0] - m[1])));
      if (d > m[2]) {
        const float s3 = s2 + m[2];
        const float q = s3 * s3 - 3 * (m[0] * m[0] + m[1] * m[1] + m[2] * m[2] - hf * hf);
        d = (s3 + std::sqrt(std::max(q, 0.0f))) / 3;
      }
    }
    return d;
  };
  auto offer = [&](int i, int j, int k, bool inside) {
    const int nb[6][3] = {{i - 1, j, k}, {i + 1, j, k}, {i, j - 1, k}, {i, j + 1, k}, {i, j, k - 1}, {i, j, k + 1}};
    for (const auto& n : nb) {
      if (n[0] < 0 || n[1] < 0 || n[2] < 0 || n[0] >= nodes[0] || n[1] >= nodes[1] || n[2] >= nodes[2]) continue;
      if (node(n[0], n[1], n[2]).known) continue;
      const float d = update(n[0], n[1], n[2]);
      Node& x = node(n[0], n[1], n[2]);
      if (d < x.dist) {
        x = {d, inside, false};
        trial.push({d, n[0], n[1], n[2]});
      }
    }
  };
  for (const NodeRecord& r : iface) node(r.i, r.j, r.k) = {std::min(std::abs(r.phi), band), r.phi < 0, true};
  for (const NodeRecord& r : iface) offer(r.i, r.j, r.k, r.phi < 0);
  std::vector<Trial> accepted;  // the band off the interface, for the grid
  while (!trial.empty()) {
    const Trial t = trial.top();
    trial.pop();
    Node& n = node(t.i, t.j, t.k);
    if (n.known || t.dist > n.dist) continue;  // a stale entry
    if (t.dist >= band) break;                 // the rest lies beyond the band
    n.known = true;
    accepted.push_back({n.inside ? -t.dist : t.dist, t.i, t.j, t.k});
    offer(t.i, t.j, t.k, n.inside);
  }

  auto grid = openvdb::FloatGrid::create(band);
  grid->setName(name);
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  grid->setTransform(openvdb::math::Transform::createLinearTransform(h));
  auto acc = grid->getAccessor();
  for (const NodeRecord& r : iface) {
    if (std::abs(r.phi) < band) acc.setValue(openvdb::Coord(r.i, r.j, r.k), r.phi);
    if (r.phi >= 0) continue;
    // The cap beyond a liquid node on a wall: air half a node out.
    const int c[3] = {r.i, r.j, r.k};
    for (int a = 0; a < 3; ++a)
      for (const int beyond : {-1, nodes[a]})
        if (c[a] == (beyond < 0 ? 0 : nodes[a] - 1)) {
          int q[3] = {c[0], c[1], c[2]};
          q[a] = beyond;
          acc.setValue(openvdb::Coord(q[0], q[1], q[2]), 0.5f * hf);
        }
  }
  for (const Trial& t : accepted) acc.setValue(openvdb::Coord(t.i, t.j, t.k), t.dist);
  // The inactive inside gets -band, so that the grid is a closed level set
  // to the tools that read it (Houdini's VDB to polygons, Blender's mesher).
  openvdb::tools::signedFloodFill(grid->tree());
  return grid;
}

}  // namespace

VdbWriter::VdbWriter(std::string folder, const decomposition::Decomposition& dec, double dx, std::string pipeline,
                     std::string scene)
    : folder_(std::move(folder)), pipeline_(std::move(pipeline)), scene_(std::move(scene)), dec_(dec), dx_(dx) {
  openvdb::initialize();  // registers the grid types; idempotent
}

std::string VdbWriter::file_name(int frame) {
  char b[64];
  std::snprintf(b, sizeof b, "frame_%05d.vdb", frame);
  return b;
}

void VdbWriter::write(const sim::Simulation& sim, int frame, double t) {
  core::Phase ph(event_);
  const particles::Particles& p = sim.particles();
  const particles::Attribute ghost = p.find("ghost_mass"), thin = p.find("thin");
  // Each level set's interface nodes, from their owners only (the ghost
  // copies would add the same node twice).
  struct Gathered {
    std::string name;
    double spacing;
    core::Index3 nodes;       // lattice points per axis
    std::vector<char> iface;  // the interface nodes (NodeRecord)
  };
  std::vector<char> points;
  std::vector<Gathered> level_sets;
  {
    core::Phase ph_gather(gather_event_);
    points = dec_.gather_to_root(packed<PointRecord>(p.size(), [&](size_t n) {
      PointRecord r{};
      for (int a = 0; a < 3; ++a) {
        r.position[a] = static_cast<float>(p.position[n][a]);
        r.velocity[a] = static_cast<float>(p.velocity[n][a]);
      }
      r.mass = static_cast<float>(p.mass[n]);
      r.ghost_mass = ghost ? static_cast<float>(p[ghost][n]) : 0.0f;
      r.id = p.id[n];
      r.thin = thin && p[thin][n] != 0 ? 1 : 0;
      return r;
    }));
    for (const auto& st : sim.stages())
      for (const stage::GridOutput& o : st->level_sets(sim.state()))
        level_sets.push_back({o.name,
                              o.spacing,
                              {o.cells[0] + 1, o.cells[1] + 1, o.cells[2] + 1},
                              dec_.gather_to_root(interface_nodes(o))});
  }
  const std::string final_path = folder_ + "/" + file_name(frame), tmp_path = final_path + ".tmp";
  int ok = 1;
  std::string err;
  if (dec_.rank() == 0) {
    try {
      openvdb::GridPtrVec grids;
      {
        core::Phase ph_points(points_event_);
        grids.push_back(points_grid(std::move(points), dx_, static_cast<bool>(ghost), static_cast<bool>(thin)));
      }
      for (const Gathered& g : level_sets) {
        core::Phase ph_level_set(level_set_event_);
        const float band = static_cast<float>(openvdb::LEVEL_SET_HALF_WIDTH * g.spacing);
        grids.push_back(level_set_grid(g.name, g.iface, g.nodes, g.spacing, band));
      }
      core::Phase ph_file(file_event_);
      openvdb::MetaMap meta;
      meta.insertMeta("time", openvdb::DoubleMetadata(t));
      meta.insertMeta("frame", openvdb::Int32Metadata(frame));
      meta.insertMeta("pipeline", openvdb::StringMetadata(pipeline_));
      meta.insertMeta("scene", openvdb::StringMetadata(scene_));
      openvdb::io::File file(tmp_path);
      if (openvdb::io::Archive::hasBloscCompression())
        file.setCompression(openvdb::io::COMPRESS_BLOSC | openvdb::io::COMPRESS_ACTIVE_MASK);
      file.write(grids, meta);
      file.close();
      std::filesystem::rename(tmp_path, final_path);
    } catch (const std::exception& e) {
      ok = 0;
      err = e.what();
      std::error_code ec;
      std::filesystem::remove(tmp_path, ec);
    }
  }
  if (!dec_.broadcast(ok)) throw std::runtime_error("cannot write " + final_path + ": " + err);
}

}  // namespace ghostflip::io
