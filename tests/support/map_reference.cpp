#include "support/map_reference.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <octomap/octomap.h>

#include "pipeline/explore/explorer.h"
#include "pipeline/io/input_limits.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"
#include "pipeline/map/roc.h"
#include "pipeline/sim/file_source.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx::test {

namespace fs = std::filesystem;

/// Every 3rd frame of a 12 s exploration from the cave's first start: ~40 scans over several metres.
constexpr double kDriveSeconds = 12.0;
constexpr std::size_t kEvery = 3;

const sim::World& cave_world() {
  static const sim::World world = sim::load_world("cave", 1);
  return world;
}

const CaveDrive& cave_drive() {
  static const CaveDrive d = [] {
    CaveDrive x;
    x.dir = test::temp_dir("cmd_map");
    x.scans = x.dir + "/scans";
    fs::create_directories(x.scans);
    rt::Runtime runtime(test::cpu_options(2));
    explore::ExplorerConfig config;
    config.duration_s = kDriveSeconds;
    config.reachable_coverage = false;
    config.after_complete = explore::AfterComplete::Continue;
    explore::Explorer explorer(runtime, cave_world(), cave_world().starts.front(), config);
    std::size_t k = 0;
    explorer.set_observer({[&](const Frame& f) {
                             if (k++ % kEvery != 0) return;
                             Frame g = f;
                             g.no_return_dirs.resize(3, 0);
                             x.frames.push_back(std::move(g));
                           },
                           {}});
    explorer.run();
    std::vector<sim::StampedPose> poses;
    std::ofstream times(x.dir + "/times.txt");
    times.precision(17);
    for (std::size_t i = 0; i < x.frames.size(); ++i) {
      char name[32];
      std::snprintf(name, sizeof name, "/%06zu.pcd", i);
      io::PointCloud cloud;
      cloud.points = x.frames[i].points;
      io::write_point_cloud(x.scans + name, cloud);
      poses.push_back({x.frames[i].t, x.frames[i].T_W_S});
      times << x.frames[i].t << "\n";
      x.frames[i].sequence = i;  // FileSource numbers frames by file
    }
    x.kitti = x.dir + "/poses_kitti.txt";
    x.tum = x.dir + "/poses_tum.txt";
    x.times = x.dir + "/times.txt";
    sim::write_poses(x.kitti, poses, sim::PoseFormat::Kitti);
    sim::write_poses(x.tum, poses, sim::PoseFormat::Tum);
    // The poses as the KITTI reader gives them back (it re-orthonormalises rotations).
    const std::vector<sim::StampedPose> back = sim::read_poses(x.kitti);
    for (std::size_t i = 0; i < x.frames.size(); ++i) x.frames[i].T_W_S = back[i].T_W_S;
    return x;
  }();
  return d;
}


int gmmx_map(const std::string& args, std::string* log) {
  return run_command(std::string(GMMX_CLI) + " --backend cpu --threads 2 map " + args + " 2>&1", log);
}

nlohmann::json read_json(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << path;
  return nlohmann::json::parse(f);
}

std::vector<Keyframe> onboard_keyframes(const std::vector<Frame>& frames, const onboard::OnboardConfig& config, int threads) {
  if (frames.empty()) return {};
  rt::Runtime runtime(cpu_options(threads));
  onboard::OnboardConfig c = config;
  const auto lim = static_cast<float>(io::input_limits().max_coordinate_m);
  c.bounds = Box{Eigen::Vector3f::Constant(-lim), Eigen::Vector3f::Constant(lim)};
  onboard::Onboard robot(runtime, c, frames.front().T_W_S.translation());
  for (const Frame& f : frames) robot.insert(f);
  return robot.gmm_map().keyframes();
}

void expect_same_keyframes(const std::vector<Keyframe>& expected, const std::vector<Keyframe>& actual) {
  ASSERT_EQ(expected.size(), actual.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    // The link stores the pose as a quaternion, so a decoded keyframe re-encodes exactly only
    // through the same decode: expected goes through the link once, as actual did.
    const auto a = link::encode_keyframe(link::decode_keyframe(link::encode_keyframe(expected[i])));
    const auto b = link::encode_keyframe(actual[i]);
    if (a == b) continue;
    std::size_t at = 0;
    while (at < std::min(a.size(), b.size()) && a[at] == b[at]) ++at;
    ADD_FAILURE() << "keyframe " << i << ": messages of " << a.size() << " and " << b.size() << " bytes differ from byte "
                  << at << "; t " << expected[i].t << " vs " << actual[i].t << ", supports " << expected[i].occupied.support
                  << "/" << expected[i].free.support << " vs " << actual[i].occupied.support << "/" << actual[i].free.support;
  }
}

void expect_close_keyframes(const std::vector<Keyframe>& expected, const std::vector<Keyframe>& actual) {
  ASSERT_EQ(expected.size(), actual.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    const Keyframe& e = expected[i];
    const Keyframe& a = actual[i];
    EXPECT_EQ(a.id, e.id);
    EXPECT_DOUBLE_EQ(a.t, e.t) << "keyframe " << i;
    EXPECT_TRUE(a.T_W_S.isApprox(e.T_W_S, 1e-12)) << "keyframe " << i;
    for (const auto& [ge, ga] : {std::pair{&e.occupied, &a.occupied}, std::pair{&e.free, &a.free}}) {
      EXPECT_EQ(ga->support, ge->support) << "keyframe " << i;
      ASSERT_EQ(ga->size(), ge->size()) << "keyframe " << i;
      for (std::size_t c = 0; c < ga->size(); ++c)
        EXPECT_LT((ga->components[c].mean_vec() - ge->components[c].mean_vec()).norm(), 1e-4f)
            << "keyframe " << i << " component " << c;
    }
  }
}

OctomapComparison compare_with_octomap(const std::string& bt_path, const std::vector<Frame>& frames,
                                       const SensorModel& sensor, double resolution_m) {
  OctomapComparison out;
  octomap::OcTree ref(resolution_m);
  ref.setProbHit(sensor.p_hit);
  ref.setProbMiss(sensor.p_miss);
  ref.setClampingThresMin(sensor.p_clamp_min);
  ref.setClampingThresMax(sensor.p_clamp_max);
  ref.setOccupancyThres(sensor.p_occupied);
  const auto t0 = std::chrono::steady_clock::now();
  for (const Frame& f : frames) {
    octomap::Pointcloud cloud;
    const Eigen::Matrix3Xf world = (f.T_W_S.cast<float>() * f.points.colwise().homogeneous());
    for (Eigen::Index i = 0; i < world.cols(); ++i) cloud.push_back(world(0, i), world(1, i), world(2, i));
    const Eigen::Vector3d o = f.T_W_S.translation();
    ref.insertPointCloud(cloud, octomap::point3d(float(o.x()), float(o.y()), float(o.z())), sensor.r_max_m);
  }
  out.octomap_insert_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ref.expand();  // every leaf at the finest resolution, so leaves and .bt cells correspond

  octomap::OcTree bt(resolution_m);
  EXPECT_TRUE(bt.readBinary(bt_path)) << bt_path;
  std::vector<float> scores;
  std::vector<std::uint8_t> labels;
  for (auto it = ref.begin_leafs(), end = ref.end_leafs(); it != end; ++it) {
    const bool occ = ref.isNodeOccupied(*it);
    labels.push_back(occ ? 1 : 0);
    (occ ? out.occupied : out.free) += 1;
    const octomap::OcTreeNode* n = bt.search(it.getKey());
    if (!n) ++out.unknown_in_bt;
    scores.push_back(n ? (bt.isNodeOccupied(n) ? 1.0f : 0.0f) : 0.5f);
  }
  out.auc = roc_auc(scores, labels);
  return out;
}

}  // namespace gmmx::test
