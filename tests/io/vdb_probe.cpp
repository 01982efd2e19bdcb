// Reads a frame_NNNNN.vdb with OpenVDB's own reader (independent of the
// writer's code) for tests/scripts/vdb_output.py:
//   vdb_probe FILE POINTS_OUT
// prints one line per grid ("grid NAME TYPE CLASS VOXEL_SIZE ACTIVE_VOXELS"
// and, for a points grid, "points COUNT" and "attribute NAME TYPE"), then
// the file's metadata ("meta KEY VALUE" for the numbers), and writes every
// point to POINTS_OUT as records of int64 id and float32 P[3], v[3], mass,
// ghost_mass, thin (0 where the attribute is absent), in the grid's order.
#include <openvdb/openvdb.h>
#include <openvdb/points/PointCount.h>
#include <openvdb/points/PointDataGrid.h>

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <string>

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: vdb_probe FILE POINTS_OUT\n");
    return 2;
  }
  openvdb::initialize();
  try {
    openvdb::io::File file(argv[1]);
    file.open();
    const openvdb::MetaMap::Ptr meta = file.getMetadata();
    for (auto it = meta->beginMeta(); it != meta->endMeta(); ++it)
      if (const auto d = openvdb::DynamicPtrCast<openvdb::DoubleMetadata>(it->second))
        std::printf("meta %s %.17g\n", it->first.c_str(), d->value());  // str() keeps 6 digits
      else if (it->second->typeName() != "string")
        std::printf("meta %s %s\n", it->first.c_str(), it->second->str().c_str());
    std::ofstream out(argv[2], std::ios::binary);
    const openvdb::GridPtrVecPtr grids = file.getGrids();
    for (const openvdb::GridBase::Ptr& base : *grids) {
      std::printf("grid %s %s %s %.17g %llu\n", base->getName().c_str(), base->type().c_str(),
                  openvdb::GridBase::gridClassToString(base->getGridClass()).c_str(), base->voxelSize()[0],
                  static_cast<unsigned long long>(base->activeVoxelCount()));
      const auto points = openvdb::gridPtrCast<openvdb::points::PointDataGrid>(base);
      if (!points) continue;
      std::printf("points %llu\n", static_cast<unsigned long long>(openvdb::points::pointCount(points->constTree())));
      const auto leaf0 = points->constTree().cbeginLeaf();
      if (!leaf0) continue;
      const openvdb::points::AttributeSet::Descriptor& d = leaf0->attributeSet().descriptor();
      for (const auto& [name, index] : d.map())
        std::printf("attribute %s %s\n", name.c_str(), d.type(index).first.c_str());
      const bool has_ghost = d.find("ghost_mass") != openvdb::points::AttributeSet::INVALID_POS;
      const bool has_thin = d.find("thin") != openvdb::points::AttributeSet::INVALID_POS;
      for (auto leaf = points->constTree().cbeginLeaf(); leaf; ++leaf) {
        openvdb::points::AttributeHandle<openvdb::Vec3f> P(leaf->constAttributeArray("P"));
        openvdb::points::AttributeHandle<openvdb::Vec3f> v(leaf->constAttributeArray("v"));
        openvdb::points::AttributeHandle<float> mass(leaf->constAttributeArray("mass"));
        openvdb::points::AttributeHandle<std::int64_t> id(leaf->constAttributeArray("id"));
        for (auto idx = leaf->beginIndexOn(); idx; ++idx) {
          // P holds the position relative to the voxel's centre, in voxels.
          const openvdb::Vec3d world = points->transform().indexToWorld(P.get(*idx) + idx.getCoord().asVec3d());
          const openvdb::Vec3f vel = v.get(*idx);
          float rec[9] = {static_cast<float>(world[0]),
                          static_cast<float>(world[1]),
                          static_cast<float>(world[2]),
                          vel[0],
                          vel[1],
                          vel[2],
                          mass.get(*idx),
                          0.0f,
                          0.0f};
          if (has_ghost)
            rec[7] = openvdb::points::AttributeHandle<float>(leaf->constAttributeArray("ghost_mass")).get(*idx);
          if (has_thin)
            rec[8] = static_cast<float>(
                openvdb::points::AttributeHandle<std::int32_t>(leaf->constAttributeArray("thin")).get(*idx));
          const std::int64_t pid = id.get(*idx);
          out.write(reinterpret_cast<const char*>(&pid), sizeof pid);
          out.write(reinterpret_cast<const char*>(rec), sizeof rec);
        }
      }
    }
    if (!out) {
      std::fprintf(stderr, "vdb_probe: cannot write %s\n", argv[2]);
      return 1;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vdb_probe: %s: %s\n", argv[1], e.what());
    return 1;
  }
  return 0;
}
