#pragma once
// Simulation worlds: a triangle mesh, the exploration bounds (a Box the explorer may not leave and
// over which coverage and entropy are measured) and declared start poses.
//
// Built-in worlds (`gmmx worlds` lists them):
//  - "cave" (default): the procedural cave (pipeline/sim/procedural_cave.h), 30 x 40 x 6 m like the
//    paper's, generated at start-up from the seed; closed mesh; 3 start poses.
//  - "mine": the procedural mine (pipeline/sim/procedural_mine.h), about 1 x 1 km with two levels
//    joined by ramps, generated at start-up from the seed; closed mesh; bounds are the mine's box;
//    3 start poses in junction rooms (level 0 centre, level 1 centre, level 0 south-west).
//  - "box-room": a closed 12 x 8 x 3 m room with a 1 m square pillar: analytic geometry for checks.
//  - "subt": the DARPA SubT virtual cave, ../shared/data/subt-cave/cave_world.obj (looked up under
//    $GMMX_DATA_DIR, then ../shared/data and ../../shared/data from the working directory); bounds
//    x 10..410, y -50..50, z -3.3..8.5; 3 declared start poses in its tunnels. Its tiles are not
//    sealed to one another, so a few rays escape and come back as no-returns.
// Any other name is a mesh path (.obj/.ply): bounds are the mesh's, and start poses come from an
// optional sidecar "<path>.world.json":
//   {"bounds": {"min": [x, y, z], "max": [x, y, z]},
//    "starts": [{"name": "a", "position": [x, y, z], "yaw_deg": 90}]}

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/sim/mesh.h"
#include "pipeline/types.h"

namespace gmmx::sim {

struct StartPose {
  std::string name;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  double yaw_rad = 0.0;
  /// The sensor/vehicle pose (yaw about world z).
  Pose pose() const;
};

struct World {
  std::string name;         ///< built-in name or the mesh path
  std::string description;
  TriangleMesh mesh;
  Box bounds;               ///< exploration bounds, world frame
  std::vector<StartPose> starts;
};

struct WorldInfo {
  std::string name;
  std::string description;
  bool available = true;    ///< false if it needs data that is absent (then `missing` says what)
  std::string missing;
};

/// The built-in worlds, "cave" first.
std::vector<WorldInfo> builtin_worlds();

/// Path of ../shared/data/<relative> by the lookup described above, or nullopt.
std::optional<std::string> find_shared_data(const std::string& relative);

/// A built-in world by name or a mesh file by path. `seed` selects the procedural cave or mine. Throws
/// io::FormatError for a malformed file, std::invalid_argument for an unknown name or absent data.
World load_world(const std::string& name_or_path, std::uint64_t seed = 1);

}  // namespace gmmx::sim
