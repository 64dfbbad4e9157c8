// Dense grid -> OctoMap file: see octomap_export.h.
#include "pipeline/map/octomap_export.h"

#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <octomap/OcTree.h>

namespace gmmx {

std::size_t write_octomap(const std::string& path, const GridView& grid, const SensorModel& model) {
  const std::string ext = std::filesystem::path(path).extension().string();
  if (ext != ".ot" && ext != ".bt") throw std::invalid_argument("write_octomap: unknown extension \"" + ext + "\" (use .ot or .bt)");
  octomap::OcTree tree(static_cast<double>(grid.spec.resolution_m));
  tree.setProbHit(model.p_hit);
  tree.setProbMiss(model.p_miss);
  tree.setClampingThresMin(model.p_clamp_min);
  tree.setClampingThresMax(model.p_clamp_max);
  tree.setOccupancyThres(model.p_occupied);
  std::size_t leaves = 0;
  const auto& s = grid.spec;
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x) {
        const std::size_t i = s.linear(x, y, z);
        if (!grid.known(i)) continue;
        const Eigen::Vector3f c = s.center_of(x, y, z);
        tree.setNodeValue(octomap::point3d(c.x(), c.y(), c.z()), grid.log_odds[i], /*lazy_eval=*/true);
        ++leaves;
      }
  tree.updateInnerOccupancy();
  // Written through our own stream: OcTree::write(filename) returns true even when the stream
  // failed (a full disk), so the result is checked after the close.
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw std::runtime_error("write_octomap: cannot open " + path + " for writing");
  const bool ok = ext == ".ot" ? tree.write(f) : tree.writeBinary(f);
  f.close();
  if (!ok || !f) throw std::runtime_error("write_octomap: writing " + path + " failed (disk full?)");
  return leaves;
}

}  // namespace gmmx
