// ROS 1 bags in: bags written with rosbag's own writer (tests/support/bag_writer.h) from the
// simulated cave drive and from the real scans of ../shared/data are read back by BagSource with the
// drive's clouds and poses (pose topics of each type, tf with tf_static, an extrinsic), poses are
// interpolated at cloud stamps, and `gmmx map --bag` gives the keyframes of the same data mapped from
// the folder; bad bags give errors that name topic, type and time, and a truncated bag maps what its
// complete chunks hold. Skipped with a message when gmmx was built without librosbag-dev.
#include <gtest/gtest.h>

#ifdef GMMX_HAVE_ROSBAG

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"
#include "pipeline/ros/bag_source.h"
#include "pipeline/sim/file_source.h"
#include "support/bag_writer.h"
#include "support/drive_bag.h"
#include "support/map_reference.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

namespace fs = std::filesystem;
using test::BagWriter;
using test::PoseMessage;

using test::kEpoch;
using test::kStampTolerance;
using test::Poses;
using test::cloud_of;
using test::extrinsic;
using test::name_of;
using test::rigid;
using test::stamped_frames;
using test::write_drive_bag;

ros::BagSourceOptions options_for(Poses poses) {
  ros::BagSourceOptions o;
  o.cloud_topic = "/points";
  switch (poses) {
    case Poses::Odometry: o.pose_topic = "/odom"; break;
    case Poses::PoseStamped:
    case Poses::PoseWithCovariance: o.pose_topic = "/pose"; break;
    case Poses::TfWithStatic: o.fixed_frame = "map"; break;
    case Poses::TfBaseOnly:
      o.fixed_frame = "map";
      o.extrinsic = extrinsic();
      break;
  }
  return o;
}

std::vector<Frame> read_all(sim::Source& s) {
  std::vector<Frame> out;
  while (auto f = s.next()) out.push_back(std::move(*f));
  return out;
}

class BagPoses : public ::testing::TestWithParam<Poses> {};

TEST_P(BagPoses, BagSourceYieldsTheDrivesCloudsAndPoses) {
  const std::string dir = test::temp_dir("bag_source");
  const std::string bag = dir + "/drive.bag";
  write_drive_bag(bag, GetParam());
  ros::BagSource source(bag, options_for(GetParam()));
  const std::vector<Frame> expected = stamped_frames();
  EXPECT_EQ(source.size(), expected.size());
  const std::vector<Frame> got = read_all(source);
  ASSERT_EQ(got.size(), expected.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_NEAR(got[i].t, expected[i].t, kStampTolerance) << i;
    EXPECT_EQ(got[i].sequence, i);
    EXPECT_TRUE(got[i].T_W_S.isApprox(expected[i].T_W_S, 1e-12)) << i << "\n" << got[i].T_W_S.matrix() << "\n"
                                                                 << expected[i].T_W_S.matrix();
    EXPECT_EQ(got[i].points, expected[i].points) << i;
  }
  EXPECT_EQ(source.skipped_outside_poses(), 0u);
  EXPECT_FALSE(source.recovered());
}

INSTANTIATE_TEST_SUITE_P(AllPoseSources, BagPoses,
                         ::testing::Values(Poses::Odometry, Poses::PoseStamped, Poses::PoseWithCovariance,
                                           Poses::TfWithStatic, Poses::TfBaseOnly),
                         [](const ::testing::TestParamInfo<Poses>& i) { return std::string(name_of(i.param)); });

TEST(BagSource, PosesAreInterpolatedAtCloudStampsAndCloudsOutsideThemSkipped) {
  const std::string bag = test::temp_dir("bag_interp") + "/interp.bag";
  // Poses at 1 Hz: x = k m, yaw = 30 k degrees. Clouds at 0.5 s before the first pose, then at
  // k + 0.25, and one after the last pose.
  auto pose_at = [](double x, double yaw_deg) {
    Pose T = Pose::Identity();
    T.translate(Eigen::Vector3d(x, 2.0, 1.0));
    T.rotate(Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()));
    return T;
  };
  Points pts(3, 4);
  pts << 1, 2, 3, 4, 0, 1, 0, 1, 0.5, 0.5, 0.5, 0.5;
  {
    BagWriter w(bag);
    w.cloud("/points", cloud_of(pts, "lidar", kEpoch - 0.5));
    for (int k = 0; k < 4; ++k) {
      w.pose("/odom", PoseMessage::Odometry, "map", "lidar", kEpoch + k, rigid(pose_at(k, 30.0 * k)));
      if (k < 3) w.cloud("/points", cloud_of(pts, "lidar", kEpoch + k + 0.25));
    }
    w.cloud("/points", cloud_of(pts, "lidar", kEpoch + 3.5));
  }
  ros::BagSourceOptions o;
  o.cloud_topic = "/points";
  o.pose_topic = "/odom";
  ros::BagSource source(bag, o);
  EXPECT_EQ(source.size(), 5u);
  const std::vector<Frame> got = read_all(source);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(source.skipped_outside_poses(), 2u);
  for (int k = 0; k < 3; ++k) {
    // Linear in translation, slerp in rotation (about one axis: the angle interpolates linearly).
    const Pose want = pose_at(k + 0.25, 30.0 * (k + 0.25));
    EXPECT_TRUE(got[static_cast<std::size_t>(k)].T_W_S.isApprox(want, 1e-9)) << k << "\n"
                                                                             << got[static_cast<std::size_t>(k)].T_W_S.matrix();
    EXPECT_EQ(got[static_cast<std::size_t>(k)].sequence, static_cast<std::uint64_t>(k + 1));
  }
}

/// The BagError or FormatError message of opening and reading the whole bag, or "".
std::string bag_error(const std::string& bag, const ros::BagSourceOptions& o) {
  try {
    ros::BagSource s(bag, o);
    read_all(s);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

void expect_parts(const std::string& msg, std::initializer_list<const char*> parts) {
  EXPECT_FALSE(msg.empty());
  for (const char* p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << msg << "' lacks '" << p << "'";
}

TEST(BagSource, BadBagsGiveErrorsNamingTopicTypeAndTime) {
  const std::string dir = test::temp_dir("bag_errors");
  Points pts(3, 2);
  pts << 1, 2, 0, 1, 0.5, 0.5;
  const Pose I = Pose::Identity();
  ros::BagSourceOptions odom;
  odom.cloud_topic = "/points";
  odom.pose_topic = "/odom";
  {
    const std::string bag = dir + "/ok.bag";
    {
      BagWriter w(bag);
      w.pose("/odom", PoseMessage::Odometry, "map", "lidar", kEpoch, rigid(I));
      w.pose("/odom", PoseMessage::Odometry, "map", "lidar", kEpoch + 1, rigid(I));
      w.cloud("/points", cloud_of(pts, "lidar", kEpoch + 0.5));
      w.text("/chatter", kEpoch, "hello");
    }
    ros::BagSourceOptions o = odom;
    o.cloud_topic = "/velodyne_points";
    expect_parts(bag_error(bag, o), {"ok.bag", "no cloud topic '/velodyne_points'", "/odom [nav_msgs/Odometry]",
                                     "/points [sensor_msgs/PointCloud2]"});
    o = odom;
    o.cloud_topic = "/chatter";
    expect_parts(bag_error(bag, o), {"topic /chatter has type std_msgs/String", "expected sensor_msgs/PointCloud2"});
    o = odom;
    o.pose_topic = "/chatter";
    expect_parts(bag_error(bag, o), {"topic /chatter has type std_msgs/String", "nav_msgs/Odometry"});
    o = odom;
    o.pose_topic.clear();
    o.fixed_frame = "map";
    expect_parts(bag_error(bag, o), {"no /tf or /tf_static topic"});
    EXPECT_EQ(bag_error(bag, odom), "");
  }
  {
    const std::string bag = dir + "/tf.bag";
    {
      BagWriter w(bag);
      w.tf(kEpoch, "map", "base_link", rigid(I));
      w.tf(kEpoch + 1, "map", "base_link", rigid(I));
      w.cloud("/points", cloud_of(pts, "lidar", kEpoch + 0.5));
    }
    ros::BagSourceOptions o;
    o.cloud_topic = "/points";
    o.fixed_frame = "map";
    expect_parts(bag_error(bag, o), {"/points at 1700000000.500000000 s", "tf cannot connect 'lidar' to 'map'", "--extrinsic"});
    o.extrinsic = extrinsic();
    EXPECT_EQ(bag_error(bag, o), "");
  }
  {
    const std::string bag = dir + "/pose_back.bag";
    {
      BagWriter w(bag);
      w.pose_at("/odom", PoseMessage::Odometry, "map", "lidar", kEpoch + 1, kEpoch, rigid(I));
      w.pose_at("/odom", PoseMessage::Odometry, "map", "lidar", kEpoch + 0.5, kEpoch + 1, rigid(I));
      w.cloud("/points", cloud_of(pts, "lidar", kEpoch + 0.7));
    }
    expect_parts(bag_error(bag, odom), {"topic /odom: pose stamp 1700000000.500000000 s goes back from the previous 1700000001.000000000 s"});
  }
  {
    const std::string bag = dir + "/cloud_back.bag";
    {
      BagWriter w(bag);
      w.pose("/odom", PoseMessage::Odometry, "map", "lidar", kEpoch, rigid(I));
      w.pose("/odom", PoseMessage::Odometry, "map", "lidar", kEpoch + 2, rigid(I));
      w.cloud_at("/points", cloud_of(pts, "lidar", kEpoch + 1.0), kEpoch + 1.0);
      w.cloud_at("/points", cloud_of(pts, "lidar", kEpoch + 0.5), kEpoch + 1.1);
    }
    expect_parts(bag_error(bag, odom), {"topic /points: cloud stamp 1700000000.500000000 s goes back from the previous 1700000001.000000000 s"});
  }
  {
    const std::string bag = dir + "/noz.bag";
    {
      BagWriter w(bag);
      w.pose("/odom", PoseMessage::Odometry, "map", "lidar", kEpoch, rigid(I));
      w.pose("/odom", PoseMessage::Odometry, "map", "lidar", kEpoch + 1, rigid(I));
      io::PointCloud2 c = cloud_of(pts, "lidar", kEpoch + 0.5);
      c.fields.erase(c.fields.begin() + 2);
      w.cloud("/points", c);
    }
    expect_parts(bag_error(bag, odom), {"/points at 1700000000.500000000 s", "no 'z' field (fields: x, y, intensity)"});
  }
  {
    const std::string not_a_bag = dir + "/text.bag";
    std::ofstream(not_a_bag) << "not a bag\n";
    expect_parts(bag_error(not_a_bag, odom), {"text.bag", "cannot read it as a ROS 1 bag"});
  }
  EXPECT_THROW(ros::pose_from_xyz_wxyz({0, 0, 0, 2, 0, 0, 0}, "--extrinsic"), std::invalid_argument);
  EXPECT_THROW(ros::pose_from_xyz_wxyz({0, 0, 0, 1, 0, 0}, "--extrinsic"), std::invalid_argument);
}

using test::gmmx_map;
using test::read_json;

TEST(CmdMapBag, BagWithOdometryOrTfGivesTheKeyframesOfTheFolder) {
  const std::string dir = test::temp_dir("cmd_map_bag");
  const std::vector<Keyframe> expected = test::onboard_keyframes(stamped_frames(), onboard::OnboardConfig{}, 2);
  ASSERT_GE(expected.size(), 2u);
  for (Poses p : {Poses::Odometry, Poses::TfWithStatic}) {
    const std::string bag = dir + "/" + name_of(p) + ".bag";
    write_drive_bag(bag, p);
    const std::string out = dir + "/out_" + name_of(p);
    const std::string poses = p == Poses::Odometry ? "--pose-topic /odom" : "--fixed-frame map";
    std::string log;
    ASSERT_EQ(gmmx_map("--bag " + bag + " --cloud-topic /points " + poses + " --cloud-points 0 --out " + out, &log), 0) << log;
    test::expect_close_keyframes(expected, link::load_map(out + "/map.gmmx"));
    const nlohmann::json s = read_json(out + "/summary.json");
    EXPECT_EQ(s["scans"].get<std::size_t>(), test::cave_drive().frames.size());
    EXPECT_EQ(s["bag"]["skipped_outside_poses"].get<std::size_t>(), 0u);
    EXPECT_FALSE(s["bag"]["recovered"].get<bool>());
  }
}

TEST(CmdMapBag, CloudStampGoingBackStopsWithTheMapSoFar) {
  const std::string dir = test::temp_dir("cmd_map_bag_back");
  const test::CaveDrive& d = test::cave_drive();
  const std::size_t bad = d.frames.size() - 4;
  const std::string bag = dir + "/back.bag";
  {
    BagWriter w(bag);
    for (std::size_t i = 0; i < d.frames.size(); ++i) {
      const double t = kEpoch + d.frames[i].t;
      w.pose("/odom", PoseMessage::Odometry, "map", "lidar", t, rigid(d.frames[i].T_W_S));
      // Frame `bad` is recorded in order but stamped before its predecessor.
      const double stamp = i == bad ? kEpoch + d.frames[i - 2].t : t;
      w.cloud_at("/points", cloud_of(d.frames[i].points, "lidar", stamp), t);
    }
  }
  const std::string out = dir + "/out";
  std::string log;
  EXPECT_EQ(gmmx_map("--bag " + bag + " --cloud-topic /points --pose-topic /odom --cloud-points 0 --out " + out, &log), 2) << log;
  EXPECT_NE(log.find("goes back"), std::string::npos) << log;
  test::expect_close_keyframes(test::onboard_keyframes(stamped_frames(bad), onboard::OnboardConfig{}, 2),
                               link::load_map(out + "/map.gmmx"));
  EXPECT_EQ(read_json(out + "/summary.json")["scans"].get<std::size_t>(), bad);
}

TEST(CmdMapBag, TruncatedBagMapsItsCompleteChunks) {
  const std::string dir = test::temp_dir("cmd_map_bag_cut");
  const std::string bag = dir + "/drive.bag";
  write_drive_bag(bag, Poses::Odometry, 0, 256 * 1024);  // small chunks: a cut loses little
  const std::string cut = dir + "/cut.bag";
  const std::string bytes = io::read_file_bytes(bag);
  io::write_file_bytes(cut, bytes.substr(0, bytes.size() * 6 / 10));
  const std::string out = dir + "/out";
  std::string log;
  const int rc = gmmx_map("--bag " + cut + " --cloud-topic /points --pose-topic /odom --cloud-points 0 --out " + out, &log);
  if (!fs::exists("/usr/bin/rosbag")) {
    EXPECT_EQ(rc, 1);
    EXPECT_NE(log.find("rosbag reindex"), std::string::npos) << log;
    GTEST_SKIP() << "rosbag (python3-rosbag) is absent: the refusal was checked, recovery skipped";
  }
  EXPECT_EQ(rc, 2) << log;
  EXPECT_NE(log.find("no index"), std::string::npos) << log;
  const nlohmann::json s = read_json(out + "/summary.json");
  EXPECT_TRUE(s["bag"]["recovered"].get<bool>());
  const std::size_t scans = s["scans"].get<std::size_t>();
  EXPECT_GT(scans, test::cave_drive().frames.size() / 3);
  EXPECT_LT(scans, test::cave_drive().frames.size());
  test::expect_close_keyframes(test::onboard_keyframes(stamped_frames(scans), onboard::OnboardConfig{}, 2),
                               link::load_map(out + "/map.gmmx"));
}

/// Real scans of ../shared/data written into a bag (x y z intensity float32, poses on tf) map to the
/// keyframes of the same scans mapped from files.
void expect_bag_matches_folder(const std::vector<std::string>& scan_files, const std::vector<Pose>& poses,
                               const std::string& map_args, const std::string& tag) {
  const std::string dir = test::temp_dir(tag);
  std::vector<sim::StampedPose> stamped;
  {
    std::ofstream list(dir + "/scans.txt");
    for (std::size_t i = 0; i < scan_files.size(); ++i) {
      list << scan_files[i] << "\n";
      stamped.push_back({0.1 * static_cast<double>(i), poses[i]});
    }
  }
  sim::write_poses(dir + "/poses.txt", stamped, sim::PoseFormat::Tum);
  {
    BagWriter w(dir + "/real.bag", true);
    for (std::size_t i = 0; i < scan_files.size(); ++i) {
      const double t = kEpoch + stamped[i].t_s;
      w.tf(t, "odom", "velodyne", rigid(poses[i]));
      w.cloud("/velodyne_points", cloud_of(io::read_point_cloud(scan_files[i]).points, "velodyne", t));
    }
    // tf past the last cloud, so every stamp lies inside the poses.
    w.tf(kEpoch + 0.1 * static_cast<double>(scan_files.size()), "odom", "velodyne", rigid(poses.back()));
  }
  std::string log;
  ASSERT_EQ(gmmx_map("--scans " + dir + "/scans.txt --poses " + dir + "/poses.txt " + map_args + " --out " + dir + "/folder", &log), 0)
      << log;
  ASSERT_EQ(gmmx_map("--bag " + dir + "/real.bag --cloud-topic /velodyne_points --fixed-frame odom " + map_args + " --out " + dir +
                         "/bag",
                     &log),
            0)
      << log;
  std::vector<Keyframe> folder = link::load_map(dir + "/folder/map.gmmx");
  for (Keyframe& k : folder) k.t += kEpoch;
  ASSERT_FALSE(folder.empty());
  test::expect_close_keyframes(folder, link::load_map(dir + "/bag/map.gmmx"));
}

TEST(CmdMapBag, RealVelodyneScansFromABagMatchTheFolder) {
  GMMX_SHARED_DATA_OR_SKIP(dir, "velodyne-hdl32");
  Eigen::Matrix4d rel;
  std::ifstream f(dir + "/relative.txt");
  for (int i = 0; i < 16; ++i) f >> rel(i / 4, i % 4);
  ASSERT_TRUE(f.good());
  expect_bag_matches_folder({dir + "/251370668.pcd", dir + "/251371071.pcd"}, {Pose::Identity(), Pose(rel)},
                            "--r-max 20 --keyframe-box 0.2,0.2,0.2 --cloud-points 0", "bag_hdl32");
}

TEST(CmdMapBag, RealFr079ScanFromABagMatchesTheFolder) {
  GMMX_SHARED_DATA_OR_SKIP(dir, "octomap-fr079");
  expect_bag_matches_folder({dir + "/scan.dat.bz2"}, {Pose::Identity()}, "--r-max 10 --cloud-points 0", "bag_fr079");
}

}  // namespace
}  // namespace gmmx

#else

TEST(CmdMapBag, Skipped) {
  GTEST_SKIP() << "skipped: gmmx was configured without ROS bag support (librosbag-dev, libtf2-dev absent; tools/setup "
                  "installs them)";
}

#endif
