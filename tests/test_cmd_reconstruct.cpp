// gmmx reconstruct end to end through the CLI: the .bt and .ot it writes, read back with liboctomap,
// hold exactly the occupancy (and, for .ot, the log-odds) of the library's reconstruction of the
// same map; the .ply outputs have the stated sizes; bad input gives a clear error and exit status 1.
#include <cstdio>
#include <fstream>
#include <memory>

#include <gtest/gtest.h>
#include <octomap/octomap.h>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/gmm_json.h"
#include "pipeline/mapping/synthetic_scan.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

/// OctoMap stores log-odds as float and clamps to the same thresholds: the values round trip within
/// float rounding of the inner-node update.
constexpr float kLogOddsTolerance = 1e-5f;

struct Fixture {
  std::string dir, map_path;
  Keyframe keyframe;
  Box box;
};

const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture x;
    x.dir = test::temp_dir("cmd_reconstruct");
    rt::Runtime runtime(rt::RuntimeOptions{rt::BackendChoice::Cpu, -1, 0, false, true});
    const Frame frame = mapping::synthetic_scan();
    x.keyframe = mapping::fit_scan(runtime, frame, SensorModel{}, mapping::MappingConfig{}).keyframe(frame, 0);
    x.map_path = x.dir + "/room.gmmx";
    link::save_map(x.map_path, std::span<const Keyframe>(&x.keyframe, 1));
    x.box.min = {-5.0f, -4.0f, -1.4f};
    x.box.max = {7.4f, 4.4f, 2.0f};
    return x;
  }();
  return f;
}

int cli(const std::string& args, std::string* out = nullptr) {
  return test::run_command(std::string(GMMX_CLI) + " --backend cpu reconstruct " + args + " 2>&1", out);
}

LocalGrid library_grid() {
  rt::Runtime runtime(rt::RuntimeOptions{rt::BackendChoice::Cpu, -1, 0, false, true});
  GmmMap map;
  map.add(fixture().keyframe);
  LocalGrid grid = LocalGrid::covering(fixture().box, LocalGridConfig{});
  reconstruct_region(runtime, map, grid, ReconstructionOptions{});
  return grid;
}

const char* kBoxArg = "--box -5,-4,-1.4,7.4,4.4,2";

TEST(CmdReconstruct, BinaryOctreeHoldsTheLibraryOccupancy) {
  const auto& f = fixture();
  const std::string out = f.dir + "/room.bt";
  std::string log;
  ASSERT_EQ(cli(f.map_path + " " + kBoxArg + " --resolution 0.2 --out " + out, &log), 0) << log;
  octomap::OcTree tree(0.1);
  ASSERT_TRUE(tree.readBinary(out));
  EXPECT_DOUBLE_EQ(tree.getResolution(), 0.2);
  const LocalGrid grid = library_grid();
  const GridView v = grid.view();
  std::size_t checked = 0, occupied = 0;
  for (int z = 0; z < v.spec.dims.z(); ++z)
    for (int y = 0; y < v.spec.dims.y(); ++y)
      for (int x = 0; x < v.spec.dims.x(); ++x) {
        const std::size_t i = v.spec.linear(x, y, z);
        const Eigen::Vector3f c = v.spec.center_of(x, y, z);
        const octomap::OcTreeNode* n = tree.search(c.x(), c.y(), c.z());
        if (!v.known(i)) {
          EXPECT_EQ(n, nullptr) << "unknown cell present in the tree at " << c.transpose();
          continue;
        }
        ASSERT_NE(n, nullptr) << "known cell missing at " << c.transpose();
        EXPECT_EQ(tree.isNodeOccupied(n), v.classify(i) == CellClass::Occupied) << c.transpose();
        occupied += v.classify(i) == CellClass::Occupied;
        ++checked;
      }
  EXPECT_GT(checked, 5000u);
  EXPECT_GT(occupied, 500u);
}

TEST(CmdReconstruct, FullOctreeKeepsLogOdds) {
  const auto& f = fixture();
  const std::string out = f.dir + "/room.ot";
  std::string log;
  ASSERT_EQ(cli(f.map_path + " " + kBoxArg + " --out " + out, &log), 0) << log;
  std::unique_ptr<octomap::AbstractOcTree> abstract(octomap::AbstractOcTree::read(out));
  ASSERT_NE(abstract, nullptr);
  auto* tree = dynamic_cast<octomap::OcTree*>(abstract.get());
  ASSERT_NE(tree, nullptr);
  const LocalGrid grid = library_grid();
  const GridView v = grid.view();
  std::size_t checked = 0;
  for (int z = 0; z < v.spec.dims.z(); ++z)
    for (int y = 0; y < v.spec.dims.y(); ++y)
      for (int x = 0; x < v.spec.dims.x(); ++x) {
        const std::size_t i = v.spec.linear(x, y, z);
        if (!v.known(i)) continue;
        const Eigen::Vector3f c = v.spec.center_of(x, y, z);
        const octomap::OcTreeNode* n = tree->search(c.x(), c.y(), c.z());
        ASSERT_NE(n, nullptr);
        EXPECT_NEAR(n->getLogOdds(), v.log_odds[i], kLogOddsTolerance);
        ++checked;
      }
  EXPECT_GT(checked, 5000u);
}

TEST(CmdReconstruct, PlyOutputsAndJsonInput) {
  const auto& f = fixture();
  std::string log;
  ASSERT_EQ(cli(f.map_path + " --samples 12345 --seed 4 --out " + f.dir + "/s.ply", &log), 0) << log;
  EXPECT_EQ(io::read_point_cloud(f.dir + "/s.ply").points.cols(), 12345);
  ASSERT_EQ(cli(f.map_path + " " + kBoxArg + " --out " + f.dir + "/occ.ply", &log), 0) << log;
  const LocalGrid grid = library_grid();
  std::size_t occupied = 0;
  for (std::size_t i = 0; i < grid.spec().cell_count(); ++i) occupied += grid.view().classify(i) == CellClass::Occupied;
  EXPECT_EQ(std::size_t(io::read_point_cloud(f.dir + "/occ.ply").points.cols()), occupied);
  // The same map as keyframe JSON gives the same voxels.
  mapping::write_keyframe_json(f.dir + "/room.json", f.keyframe);
  ASSERT_EQ(cli(f.dir + "/room.json " + kBoxArg + " --out " + f.dir + "/occ_json.ply", &log), 0) << log;
  EXPECT_EQ(std::size_t(io::read_point_cloud(f.dir + "/occ_json.ply").points.cols()), occupied);
}

TEST(CmdReconstruct, BadInputIsAClearError) {
  const auto& f = fixture();
  std::string log;
  EXPECT_EQ(cli(f.map_path + " --box 1,2,3 --out " + f.dir + "/x.bt", &log), 1);
  EXPECT_NE(log.find("--box expects 6 numbers"), std::string::npos) << log;
  EXPECT_EQ(cli(f.map_path + " --box 0,0,0,-1,1,1 --out " + f.dir + "/x.bt", &log), 1);
  EXPECT_EQ(cli(f.map_path + " " + kBoxArg + " --out " + f.dir + "/x.xyz", &log), 1);
  EXPECT_NE(log.find("unknown extension"), std::string::npos) << log;
  EXPECT_EQ(cli(f.dir + "/missing.gmmx " + kBoxArg + " --out " + f.dir + "/x.bt", &log), 1);
  {
    std::ofstream bad(f.dir + "/corrupt.gmmx", std::ios::binary);
    bad << "GMXL this is not a map";
  }
  EXPECT_EQ(cli(f.dir + "/corrupt.gmmx " + kBoxArg + " --out " + f.dir + "/x.bt", &log), 1);
  EXPECT_NE(log.find("corrupt.gmmx"), std::string::npos) << log;
}

}  // namespace
}  // namespace gmmx
