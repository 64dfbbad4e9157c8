// gmmx map end to end through the CLI over a scan folder with a pose file: a simulated drive in the
// cave (frames recorded from the explorer, written as PCD files with KITTI and TUM poses) gives the
// keyframes of the onboard module fed the same frames directly; the summary, ledger, map cloud and
// .bt agree with them and with OctoMap's insertion of the raw scans; real-time replay drops frames
// only when mapping cannot keep up; bad input stops with a clear message and keeps the map so far.
// The real HDL-32 scans of ../shared/data are mapped the same way (skipped when absent).
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "pipeline/explore/explorer.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"
#include "pipeline/sim/file_source.h"
#include "pipeline/sim/ray_caster.h"
#include "support/map_reference.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

namespace fs = std::filesystem;

using test::CaveDrive;

const CaveDrive& drive() { return test::cave_drive(); }
const sim::World& cave() { return test::cave_world(); }

using test::gmmx_map;
using test::read_json;

std::string kitti_args(const CaveDrive& d) { return "--scans " + d.scans + " --poses " + d.kitti + " --times " + d.times; }

TEST(CmdMap, ScanFolderWithKittiPosesGivesTheOnboardModulesKeyframes) {
  const CaveDrive& d = drive();
  ASSERT_GE(d.frames.size(), 30u);
  const std::string out = d.dir + "/out_kitti";
  std::string log;
  ASSERT_EQ(gmmx_map(kitti_args(d) + " --out " + out + " --cloud-points 20000", &log), 0) << log;

  const std::vector<Keyframe> expected = test::onboard_keyframes(d.frames, onboard::OnboardConfig{}, 1);
  ASSERT_GE(expected.size(), 2u) << "the drive should leave the first keyframe box";
  const std::vector<Keyframe> got = link::load_map(out + "/map.gmmx");
  test::expect_same_keyframes(expected, got);

  const nlohmann::json s = read_json(out + "/summary.json");
  EXPECT_EQ(s["scans"].get<std::size_t>(), d.frames.size());
  EXPECT_EQ(s["frames_read"].get<std::size_t>(), d.frames.size());
  EXPECT_EQ(s["frames_dropped"].get<std::size_t>(), 0u);
  EXPECT_EQ(s["keyframes"].get<std::size_t>(), expected.size());
  EXPECT_TRUE(s["error"].is_null());
  std::uint64_t bytes = 0;
  std::size_t components = 0;
  for (const auto& kf : expected) {
    bytes += link::encode_keyframe(kf).size();
    components += kf.occupied.size() + kf.free.size();
  }
  EXPECT_EQ(s["bytes_sent"].get<std::uint64_t>(), bytes);
  EXPECT_EQ(s["components"].get<std::size_t>(), components);
  std::size_t points = 0;
  for (const Frame& f : d.frames) points += static_cast<std::size_t>(f.points.cols());
  EXPECT_EQ(s["points"].get<std::size_t>() + s["dropped_points"].get<std::size_t>(), points);

  // Per-scan stage times: "scan" over every scan, the fit once per keyframe, ordered percentiles.
  std::map<std::string, nlohmann::json> stages;
  for (const auto& row : s["stages"]) stages[row["name"].get<std::string>()] = row;
  ASSERT_TRUE(stages.count("scan") && stages.count("map.split") && stages.count("map.fit"));
  EXPECT_EQ(s["stages"][0]["name"], "scan");
  EXPECT_EQ(stages["scan"]["scans"].get<std::size_t>(), d.frames.size());
  EXPECT_EQ(stages["map.split"]["scans"].get<std::size_t>(), d.frames.size());
  EXPECT_EQ(stages["map.fit"]["scans"].get<std::size_t>(), expected.size());
  for (const auto& [name, row] : stages) {
    EXPECT_LE(row["p50_ms"].get<double>(), row["p95_ms"].get<double>()) << name;
    EXPECT_LE(row["p95_ms"].get<double>(), row["max_ms"].get<double>()) << name;
    EXPECT_GT(row["max_ms"].get<double>(), 0.0) << name;
  }
  EXPECT_LE(stages["map.fit"]["total_s"].get<double>(), stages["scan"]["total_s"].get<double>());

  // ledger.csv: the last row of each method carries its total.
  std::ifstream ledger(out + "/ledger.csv");
  std::string line;
  std::getline(ledger, line);
  EXPECT_EQ(line, "second,method,bytes,cumulative_bytes");
  std::map<std::string, std::uint64_t> cumulative;
  while (std::getline(ledger, line)) {
    std::stringstream ss(line);
    std::string sec, method, b, cum;
    std::getline(ss, sec, ',');
    std::getline(ss, method, ',');
    std::getline(ss, b, ',');
    std::getline(ss, cum, ',');
    cumulative[method] = std::stoull(cum);
  }
  EXPECT_EQ(cumulative["mcg"], bytes);
  EXPECT_EQ(cumulative["raw"], s["bytes_raw"].get<std::uint64_t>());

  // map_cloud.ply: samples of the occupied GMMs lie on the cave's walls.
  const io::PointCloud cloud = io::read_point_cloud(out + "/map_cloud.ply");
  ASSERT_EQ(cloud.points.cols(), 20000);
  const sim::RayCaster caster(cave().mesh);
  std::size_t near = 0;
  for (Eigen::Index i = 0; i < cloud.points.cols(); ++i) near += caster.closest_distance(cloud.points.col(i), 1.0f) < 0.3f;
  EXPECT_GT(static_cast<double>(near) / 20000.0, 0.9) << near << " of 20000 samples within 0.3 m of the mesh";

  // map.bt against OctoMap's insertion of the same raw scans at 0.2 m.
  const test::OctomapComparison cmp = test::compare_with_octomap(out + "/map.bt", d.frames, SensorModel{}, 0.2);
  std::printf("[ measured ] cave drive, %zu scans: .bt ROC AUC vs OctoMap at 0.2 m %.4f (%zu occupied, %zu free, "
              "%zu unknown in .bt); OctoMap insertion %.3f s, gmmx per-scan mapping total %.3f s\n",
              d.frames.size(), cmp.auc, cmp.occupied, cmp.free, cmp.unknown_in_bt, cmp.octomap_insert_s,
              stages["scan"]["total_s"].get<double>());
  EXPECT_GE(cmp.auc, 0.85);
  ASSERT_TRUE(s.contains("reconstruction"));
  EXPECT_GT(s["reconstruction"]["leaves"].get<std::size_t>(), 0u);
}

TEST(CmdMap, TumPosesGiveTheSameKeyframesAsKitti) {
  const CaveDrive& d = drive();
  const std::string out = d.dir + "/out_tum";
  std::string log;
  ASSERT_EQ(gmmx_map("--scans " + d.scans + " --poses " + d.tum + " --pose-format tum --cloud-points 0 --out " + out, &log), 0)
      << log;
  const std::vector<Keyframe> expected = test::onboard_keyframes(d.frames, onboard::OnboardConfig{}, 2);
  const std::vector<Keyframe> got = link::load_map(out + "/map.gmmx");
  // TUM stores a quaternion: the rotation comes back within rounding, the sensor-frame fit is the same.
  test::expect_close_keyframes(expected, got);
  EXPECT_FALSE(fs::exists(out + "/map_cloud.ply"));
}

TEST(CmdMap, RealtimeReplayDropsFramesOnlyWhenMappingCannotKeepUp) {
  const CaveDrive& d = drive();
  // Recorded at 10 kHz: mapping a scan takes far longer than 0.1 ms, so frames are superseded.
  std::string log;
  const std::string fast = d.dir + "/out_fast";
  ASSERT_EQ(gmmx_map("--scans " + d.scans + " --poses " + d.kitti + " --rate 10000 --realtime --cloud-points 0 --out " + fast, &log), 0)
      << log;
  const nlohmann::json f = read_json(fast + "/summary.json");
  EXPECT_EQ(f["frames_read"].get<std::size_t>(), d.frames.size());
  EXPECT_GT(f["frames_dropped"].get<std::size_t>(), 0u);
  EXPECT_EQ(f["scans"].get<std::size_t>() + f["frames_dropped"].get<std::size_t>(), d.frames.size());
  EXPECT_NE(log.find("dropped (real time)"), std::string::npos) << log;

  // Recorded at 20 Hz: the replay takes the recording's duration.
  const std::string slow = d.dir + "/out_slow";
  ASSERT_EQ(gmmx_map("--scans " + d.scans + " --poses " + d.kitti + " --rate 20 --realtime --cloud-points 0 --out " + slow, &log), 0)
      << log;
  const nlohmann::json s = read_json(slow + "/summary.json");
  EXPECT_EQ(s["scans"].get<std::size_t>() + s["frames_dropped"].get<std::size_t>(), d.frames.size());
  EXPECT_GE(s["wall_s"].get<double>(), static_cast<double>(d.frames.size() - 1) / 20.0);
  EXPECT_DOUBLE_EQ(s["t_last_s"].get<double>() - s["t_first_s"].get<double>(), static_cast<double>(d.frames.size() - 1) / 20.0);
}

TEST(CmdMap, BadScanMidwayStopsWithTheMapOfTheScansBefore) {
  const CaveDrive& d = drive();
  const std::string scans = d.dir + "/scans_bad";
  fs::create_directories(scans);
  for (const auto& e : fs::directory_iterator(d.scans)) fs::copy_file(e.path(), scans + "/" + e.path().filename().string());
  const std::size_t bad = d.frames.size() - 5;
  char name[32];
  std::snprintf(name, sizeof name, "/%06zu.pcd", bad);
  fs::resize_file(scans + name, fs::file_size(scans + name) / 2);  // truncated body
  const std::string out = d.dir + "/out_bad";
  std::string log;
  EXPECT_EQ(gmmx_map("--scans " + scans + " --poses " + d.kitti + " --times " + d.times + " --out " + out, &log), 2) << log;
  EXPECT_NE(log.find(std::string(name).substr(1)), std::string::npos) << log;
  EXPECT_NE(log.find("stopped"), std::string::npos) << log;
  const nlohmann::json s = read_json(out + "/summary.json");
  EXPECT_EQ(s["scans"].get<std::size_t>(), bad);
  EXPECT_NE(s["error"].get<std::string>().find(std::string(name).substr(1)), std::string::npos);
  const std::vector<Frame> before(d.frames.begin(), d.frames.begin() + static_cast<std::ptrdiff_t>(bad));
  test::expect_same_keyframes(test::onboard_keyframes(before, onboard::OnboardConfig{}, 2), link::load_map(out + "/map.gmmx"));
  EXPECT_TRUE(fs::exists(out + "/map.bt"));
}

TEST(CmdMap, BadArgumentsAndPoseFilesAreRefusedBeforeMapping) {
  const CaveDrive& d = drive();
  const std::string out = d.dir + "/out_refused";
  std::string log;
  EXPECT_EQ(gmmx_map("--scans " + d.scans + " --out " + out, &log), 1);
  EXPECT_NE(log.find("--poses"), std::string::npos) << log;
  EXPECT_EQ(gmmx_map("--out " + out, &log), 1);
  EXPECT_NE(log.find("either --scans"), std::string::npos) << log;
  // One pose fewer than scans.
  const std::string short_poses = d.dir + "/short.txt";
  {
    std::ifstream in(d.kitti);
    std::ofstream o(short_poses);
    std::string line;
    for (std::size_t i = 0; i + 1 < d.frames.size() && std::getline(in, line); ++i) o << line << "\n";
  }
  EXPECT_EQ(gmmx_map("--scans " + d.scans + " --poses " + short_poses + " --out " + out, &log), 1);
  EXPECT_NE(log.find("short.txt"), std::string::npos) << log;
  // TUM times that go back.
  const std::string back = d.dir + "/back.txt";
  {
    std::ofstream o(back);
    for (std::size_t i = 0; i < d.frames.size(); ++i) o << (i == 3 ? 0.05 : 0.1 * static_cast<double>(i)) << " 0 0 0 0 0 0 1\n";
  }
  EXPECT_EQ(gmmx_map("--scans " + d.scans + " --poses " + back + " --out " + out, &log), 1);
  EXPECT_NE(log.find("back.txt"), std::string::npos) << log;
  EXPECT_EQ(gmmx_map(kitti_args(d) + " --box 1,2,3 --out " + out, &log), 1);
  EXPECT_NE(log.find("--box"), std::string::npos) << log;
  EXPECT_EQ(gmmx_map(kitti_args(d) + " --keyframe-box 1,-1,1 --out " + out, &log), 1);
  EXPECT_NE(log.find("keyframe"), std::string::npos) << log;
}

/// The two real HDL-32 scans with the ground-truth transform between them (the second scan's pose
/// in the first's frame), mapped at r_max 20 m with small keyframe boxes so both become keyframes.
TEST(CmdMap, RealVelodyneScansMatchTheOnboardModuleAndOctomap) {
  GMMX_SHARED_DATA_OR_SKIP(dir, "velodyne-hdl32");
  const std::string tmp = test::temp_dir("cmd_map_hdl32");
  Eigen::Matrix4d rel;
  {
    std::ifstream f(dir + "/relative.txt");
    for (int i = 0; i < 16; ++i) f >> rel(i / 4, i % 4);
    ASSERT_TRUE(f.good());
  }
  std::vector<sim::StampedPose> poses{{0.0, Pose::Identity()}, {0.1, Pose(rel)}};
  sim::write_poses(tmp + "/poses.txt", poses, sim::PoseFormat::Kitti);
  {
    std::ofstream list(tmp + "/scans.txt");
    list << dir << "/251370668.pcd\n" << dir << "/251371071.pcd\n";
  }
  const std::string out = tmp + "/out";
  std::string log;
  ASSERT_EQ(gmmx_map("--scans " + tmp + "/scans.txt --poses " + tmp + "/poses.txt --r-max 20 --keyframe-box 0.2,0.2,0.2 --out " + out,
                     &log),
            0)
      << log;
  sim::FileSource files(tmp + "/scans.txt", tmp + "/poses.txt");
  std::vector<Frame> frames;
  while (auto f = files.next()) frames.push_back(std::move(*f));
  onboard::OnboardConfig config;
  config.sensor.r_max_m = 20.0;
  config.map.keyframe_half_extent_m = Eigen::Vector3d::Constant(0.2);
  const std::vector<Keyframe> expected = test::onboard_keyframes(frames, config, 1);
  ASSERT_EQ(expected.size(), 2u);
  test::expect_same_keyframes(expected, link::load_map(out + "/map.gmmx"));
  const nlohmann::json s = read_json(out + "/summary.json");
  const test::OctomapComparison cmp = test::compare_with_octomap(out + "/map.bt", frames, config.sensor, 0.2);
  std::printf("[ measured ] HDL-32 scans (r_max 20 m): .bt ROC AUC vs OctoMap at 0.2 m %.4f (%zu occupied, %zu free); "
              "OctoMap insertion %.3f s, gmmx mapping %.3f s for both scans\n",
              cmp.auc, cmp.occupied, cmp.free, cmp.octomap_insert_s, s["stages"][0]["total_s"].get<double>());
  EXPECT_GE(cmp.auc, 0.8);

  // The paper's 10 components per window describe the surfaces within its r_max of 5 m; at 20 m a
  // window spans 16 times the area and the far surfaces blur (docs/recorded.md, "Range and
  // components"). Components in proportion to r_max (40 at 20 m) bring the AUC from 0.83 to about
  // the aim of 0.9 (0.899 with every point fitted); bounded at 0.89.
  const std::string out40 = tmp + "/out40";
  ASSERT_EQ(gmmx_map("--scans " + tmp + "/scans.txt --poses " + tmp + "/poses.txt --r-max 20 --components 40 " +
                         "--keyframe-box 0.2,0.2,0.2 --cloud-points 0 --out " + out40,
                     &log),
            0)
      << log;
  const test::OctomapComparison cmp40 = test::compare_with_octomap(out40 + "/map.bt", frames, config.sensor, 0.2);
  std::printf("[ measured ] HDL-32 scans (r_max 20 m, 40 components per window): .bt ROC AUC %.4f\n", cmp40.auc);
  EXPECT_GE(cmp40.auc, 0.89);
}

}  // namespace
}  // namespace gmmx
