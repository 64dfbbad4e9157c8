// The closed exploration loop (issue 6): short deterministic runs in the built-in cave.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "pipeline/explore/explorer.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

struct ExploreRun {
  RunSummary summary;
  std::vector<TrajectorySample> trajectory;
  std::vector<MetricsSample> metrics;
};

/// Runs the explorer step by step, keeping every trajectory and metrics row in memory too.
ExploreRun run_explorer(explore::MapMode mode, double duration_s, int threads, std::uint64_t seed = 1) {
  static const sim::World world = sim::load_world("cave", 1);
  rt::Runtime runtime(test::cpu_options(threads));
  explore::ExplorerConfig config;
  config.onboard.mode = mode;
  config.duration_s = duration_s;
  config.seed = seed;
  explore::Explorer explorer(runtime, world, world.starts.front(), config);
  const std::string dir = test::temp_dir("explore");
  RunRecorder recorder(dir);
  ExploreRun run;
  run.summary = explorer.run(&recorder);
  std::ifstream traj(dir + "/trajectory.csv");
  std::string line;
  std::getline(traj, line);
  EXPECT_EQ(line.rfind("t,x,y,z,yaw", 0), 0u) << line;
  while (std::getline(traj, line)) {
    TrajectorySample s;
    char c = 0;
    std::stringstream ss(line);
    ss >> s.t >> c >> s.x >> c >> s.y >> c >> s.z >> c >> s.yaw;
    run.trajectory.push_back(s);
  }
  std::ifstream met(dir + "/metrics.csv");
  std::getline(met, line);
  EXPECT_EQ(line.rfind("t,entropy_nats,explored_m3,bytes_sent", 0), 0u) << line;
  while (std::getline(met, line)) {
    MetricsSample m;
    char c = 0;
    std::stringstream ss(line);
    ss >> m.t >> c >> m.entropy_nats >> c >> m.explored_m3 >> c >> m.bytes_sent;
    run.metrics.push_back(m);
  }
  // plans.csv: one row per planning round (1 Hz, from t = 0), each naming its feasible count and, when
  // one was feasible, the chosen library.
  std::ifstream plans(dir + "/plans.csv");
  std::getline(plans, line);
  EXPECT_EQ(line.rfind("t,x,y,z,yaw,speed_mps,candidates,feasible,chosen_library", 0), 0u) << line;
  std::size_t plan_rows = 0;
  while (std::getline(plans, line)) {
    double t = 0.0, v = 0.0;
    int candidates = 0, feasible = 0, library = 0;
    char c = 0;
    std::stringstream ss(line);
    ss >> t >> c;
    for (int k = 0; k < 5; ++k) ss >> v >> c;
    ss >> candidates >> c >> feasible >> c >> library;
    EXPECT_NEAR(t, static_cast<double>(plan_rows), 1e-6) << line;
    EXPECT_EQ(candidates, 67) << line;
    EXPECT_TRUE(feasible > 0 ? library >= 1 && library <= 6 : library == -1) << line;
    ++plan_rows;
  }
  EXPECT_EQ(plan_rows, static_cast<std::size_t>(std::floor(duration_s + 1e-9)) + 1);
  std::ifstream sj(dir + "/summary.json");
  const auto j = nlohmann::json::parse(sj);
  for (const char* key : {"mode", "duration_s", "bytes_sent", "entropy_start_nats", "entropy_end_nats", "collisions",
                          "min_clearance_m"})
    EXPECT_TRUE(j.contains(key)) << key;
  return run;
}

void expect_explores(const ExploreRun& run, double duration_s) {
  const RunSummary& s = run.summary;
  EXPECT_NEAR(s.duration_s, duration_s, 1e-6);
  EXPECT_EQ(s.collisions, 0);
  EXPECT_LT(s.entropy_end_nats, s.entropy_start_nats);
  // The sensor rate (10 Hz) and the metrics rate (1 Hz), first and last rows included.
  EXPECT_EQ(run.trajectory.size(), static_cast<std::size_t>(std::lround(duration_s * 10)) + 1);
  ASSERT_GE(run.metrics.size(), static_cast<std::size_t>(duration_s) + 1);
  // Entropy is not monotone (a hit on a free cell moves it back toward p = 0.5), but a known cell of
  // the global grid never becomes unknown again and bytes only accumulate.
  for (std::size_t i = 1; i < run.metrics.size(); ++i) {
    EXPECT_GE(run.metrics[i].explored_m3, run.metrics[i - 1].explored_m3 - 1e-9) << "row " << i;
    EXPECT_GE(run.metrics[i].bytes_sent, run.metrics[i - 1].bytes_sent) << "row " << i;
  }
  EXPECT_GT(run.metrics.back().explored_m3, run.metrics.front().explored_m3);
  // It moves: a planner that never finds a feasible action would leave the vehicle at the start.
  EXPECT_GT(s.distance_travelled_m, 5.0);
  EXPECT_LT(s.plans_stopped, s.plans);
}

TEST(Explore, McgRunReducesEntropyWithoutCollision) {
  const ExploreRun run = run_explorer(explore::MapMode::Mcg, 30.0, 2);
  expect_explores(run, 30.0);
  EXPECT_GE(run.summary.keyframes, 2u);
  // Every byte MCG sends is a keyframe message in link format v2: about 200 components of 2 to 16
  // bytes each (v1: 40).
  EXPECT_GT(run.summary.bytes_sent, run.summary.keyframes * 100 * 2);
  EXPECT_LT(run.summary.bytes_sent, run.summary.keyframes * 250 * 16 + run.summary.keyframes * 512);
}

TEST(Explore, OgRunReducesEntropyAndSendsMoreThanMcg) {
  const ExploreRun og = run_explorer(explore::MapMode::Og, 30.0, 2);
  expect_explores(og, 30.0);
  const ExploreRun mcg = run_explorer(explore::MapMode::Mcg, 30.0, 2);
  EXPECT_GT(og.summary.bytes_sent, 10 * mcg.summary.bytes_sent)
      << "OG changesets should cost far more than GMM keyframes (paper: ~150x)";
}

TEST(Explore, SameSeedSameTrajectoryWhateverTheThreadCount) {
  const ExploreRun a = run_explorer(explore::MapMode::Mcg, 12.0, 1);
  const ExploreRun b = run_explorer(explore::MapMode::Mcg, 12.0, 2);
  ASSERT_EQ(a.trajectory.size(), b.trajectory.size());
  for (std::size_t i = 0; i < a.trajectory.size(); ++i) {
    ASSERT_EQ(a.trajectory[i].x, b.trajectory[i].x) << "tick " << i;
    ASSERT_EQ(a.trajectory[i].y, b.trajectory[i].y) << "tick " << i;
    ASSERT_EQ(a.trajectory[i].z, b.trajectory[i].z) << "tick " << i;
    ASSERT_EQ(a.trajectory[i].yaw, b.trajectory[i].yaw) << "tick " << i;
  }
  EXPECT_EQ(a.summary.bytes_sent, b.summary.bytes_sent);
  EXPECT_EQ(a.summary.entropy_end_nats, b.summary.entropy_end_nats);
}

TEST(Explore, RejectsBadConfigurationAndStarts) {
  const sim::World world = sim::load_world("cave", 1);
  rt::Runtime runtime(test::cpu_options(1));
  explore::ExplorerConfig config;
  config.duration_s = -1.0;
  EXPECT_THROW(explore::Explorer(runtime, world, world.starts.front(), config), std::invalid_argument);
  config = {};
  sim::StartPose outside;
  outside.name = "outside";
  outside.position_m = world.bounds.max.cast<double>() + Eigen::Vector3d::Constant(10.0);
  EXPECT_THROW(explore::Explorer(runtime, world, outside, config), std::invalid_argument);
  EXPECT_THROW(explore::parse_mode("voxblox"), std::invalid_argument);
}

TEST(Explore, RefusesAStartInsideASolidOrOutsideTheWorld) {
  rt::Runtime runtime(test::cpu_options(1));
  explore::ExplorerConfig config;
  config.reachable_coverage = false;
  auto refusal = [&](const sim::World& world, const Eigen::Vector3d& p) -> std::string {
    try {
      explore::Explorer(runtime, world, sim::StartPose{"probe", p, 0.0}, config);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  // box-room: the centre of its 1 m pillar is 0.5 m from the nearest wall, as far as the planner
  // needs, so only the ray test tells it from free space (the run used to start there and hover).
  const sim::World room = sim::load_world("box-room", 1);
  const std::string pillar = refusal(room, {6.0, 4.0, 1.5});
  EXPECT_NE(pillar.find("'probe' at (6, 4, 1.5) is inside a solid or outside the world"), std::string::npos) << pillar;
  EXPECT_EQ(refusal(room, {6.0, 2.5, 1.5}), "");  // beside the pillar, 1 m from it
  for (const auto& start : room.starts) EXPECT_EQ(refusal(room, start.position_m), "") << start.name;
  const sim::World cave = sim::load_world("cave", 1);
  for (const auto& start : cave.starts) EXPECT_EQ(refusal(cave, start.position_m), "") << start.name;

  // Two closed 4 m rooms 2 m apart in one box of bounds: a point between them is inside the bounds
  // and 1 m from both walls, but outside the world's free space.
  sim::World two;
  two.name = "two-rooms";
  two.mesh = sim::box_mesh(Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(4, 4, 4));
  two.mesh.append(sim::box_mesh(Eigen::Vector3f(6, 0, 0), Eigen::Vector3f(10, 4, 4)));
  two.bounds = Box{Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(10, 4, 4)};
  const std::string between = refusal(two, {5.0, 2.0, 2.0});
  EXPECT_NE(between.find("25 of 25 rays from it cross the mesh an even number of times"), std::string::npos) << between;
  EXPECT_EQ(refusal(two, {2.0, 2.0, 2.0}), "");
  EXPECT_EQ(refusal(two, {8.5, 1.5, 2.5}), "");
}

TEST(Explore, RealTimeModeRunsMappingAndPlanningConcurrently) {
  const sim::World world = sim::load_world("cave", 1);
  rt::Runtime runtime(test::cpu_options(2));
  explore::ExplorerConfig config;
  config.duration_s = 3.0;
  explore::Explorer explorer(runtime, world, world.starts.front(), config);
  const RunSummary s = explorer.run_realtime();
  EXPECT_EQ(s.collisions, 0);
  EXPECT_GE(s.wall_s, 2.9) << "real-time mode follows the wall clock";
  EXPECT_GT(s.frames, 0u);
  EXPECT_EQ(s.frames + s.frames_dropped, 31u) << "every tick of 3 s at 10 Hz is mapped or counted as dropped";
  EXPECT_LT(s.entropy_end_nats, s.entropy_start_nats);
}

TEST(Explore, EvaluateRunsATinyCampaignAndWritesTheReport) {
  if (test::run_command("/usr/bin/python3 -c 'import matplotlib' 2>/dev/null") != 0)
    GTEST_SKIP() << "/usr/bin/python3 with matplotlib is absent (tools/setup installs python3-matplotlib)";
  const std::string dir = test::temp_dir("evaluate");
  std::string out;
  const int rc = test::run_command(std::string(GMMX_CLI) + " --threads 2 evaluate --world cave --trials 1 --starts 1 --duration 4 --out " +
                                       dir + " 2>&1",
                                   &out);
  ASSERT_EQ(rc, 0) << out;
  for (const char* f : {"/report.md", "/auc_study.json", "/plots/entropy.png", "/plots/data.svg",
                        "/trials/mcg-s0-t0/summary.json", "/trials/og-s0-t0/metrics.csv"})
    EXPECT_TRUE(std::filesystem::exists(dir + f)) << f << "\n" << out;
  std::ifstream report(dir + "/report.md");
  std::stringstream text;
  text << report.rdbuf();
  EXPECT_NE(text.str().find("| MCG | 1 |"), std::string::npos) << text.str();
  EXPECT_NE(text.str().find("| OG | 1 |"), std::string::npos) << text.str();
  EXPECT_NE(text.str().find("Windowed vs windowless"), std::string::npos);
}

}  // namespace
}  // namespace gmmx
