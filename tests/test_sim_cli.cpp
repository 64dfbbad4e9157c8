// gmmx sim / gmmx worlds end to end: the written scan reads back with the reported counts and lies
// on the box room's walls; bad arguments fail with a message.
#include <cmath>

#include <gtest/gtest.h>

#include "pipeline/io/point_cloud_io.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

TEST(SimCli, ScanOfTheBoxRoomLiesOnItsWalls) {
  const std::string out = test::temp_dir("sim_cli") + "/room.pcd";
  std::string text;
  ASSERT_EQ(test::run_command(std::string(GMMX_CLI) + " --threads 2 sim --world box-room --pose 3,2,1,30 --noise 0 "
                                  "--world-frame --out " + out + " 2>&1", &text), 0) << text;
  EXPECT_NE(text.find("28800 returns"), std::string::npos) << text;
  const io::PointCloud c = io::read_point_cloud(out);
  ASSERT_EQ(c.points.cols(), 28800);
  for (Eigen::Index i = 0; i < c.points.cols(); ++i) {
    const Eigen::Vector3f p = c.points.col(i);
    // On a wall of [0,12]x[0,8]x[0,3] or of the pillar [5.5,6.5]x[3.5,4.5]: some coordinate at a face.
    float d = 1e9f;
    for (float v : {std::abs(p.x()), std::abs(p.x() - 12), std::abs(p.y()), std::abs(p.y() - 8), std::abs(p.z()),
                    std::abs(p.z() - 3), std::abs(p.x() - 5.5f), std::abs(p.x() - 6.5f), std::abs(p.y() - 3.5f),
                    std::abs(p.y() - 4.5f)})
      d = std::min(d, v);
    ASSERT_LT(d, 1e-3f) << p.transpose();  // float32 world-frame coordinates of ~10 m
  }
}

TEST(SimCli, WorldsListsTheBuiltinsAndErrorsAreClear) {
  std::string text;
  ASSERT_EQ(test::run_command(std::string(GMMX_CLI) + " worlds 2>&1", &text), 0) << text;
  for (const char* w : {"cave:", "mine:", "box-room:", "subt:", "start 0"}) EXPECT_NE(text.find(w), std::string::npos) << text;
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " sim --world nowhere --out /tmp/x.pcd 2>&1", &text), 0);
  EXPECT_NE(text.find("unknown world 'nowhere'"), std::string::npos) << text;
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " sim --world box-room --pose 1,2 --out /tmp/x.pcd 2>&1", &text), 0);
  EXPECT_NE(text.find("--pose expects 4 numbers"), std::string::npos) << text;
}

}  // namespace
}  // namespace gmmx
