// The team over DDS (docs/team.md), as processes on loopback: `gmmx team` starts the robots and the
// base station (each test in a DDS domain of its own, CYCLONEDDS_URI restricted to 127.0.0.1, under
// `timeout`, children killed with the launcher), and the tests check what the processes wrote
// against each robot's own record of what it published.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "support/test_support.h"

namespace gmmx {
namespace {

namespace fs = std::filesystem;

#ifdef GMMX_HAVE_DDS

/// A DDS domain per test (and per test process, so parallel ctest runs do not meet).
int domain_for(int test) { return 100 + static_cast<int>(getpid() % 16) * 8 + test; }  // <= 227: DDS domains end at 232

nlohmann::json read_json(const fs::path& p) {
  std::ifstream f(p);
  EXPECT_TRUE(f.good()) << p;
  if (!f) return nlohmann::json::object();
  return nlohmann::json::parse(f);
}

std::string read_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  EXPECT_TRUE(f.good()) << p;
  std::ostringstream bytes;
  bytes << f.rdbuf();
  return bytes.str();
}

/// Keyframe ids in a robot's published.csv (written as each keyframe first goes out).
std::set<std::uint64_t> published_ids(const fs::path& robot_dir) {
  std::ifstream f(robot_dir / "published.csv");
  EXPECT_TRUE(f.good()) << robot_dir;
  std::set<std::uint64_t> ids;
  std::string line;
  std::getline(f, line);
  while (std::getline(f, line))
    if (!line.empty()) ids.insert(std::stoull(line.substr(0, line.find(','))));
  return ids;
}

/// Keyframe ids of robot r the base station holds, from its arrivals log.
std::set<std::uint64_t> base_ids(const fs::path& base_dir, int robot) {
  std::ifstream f(base_dir / "arrivals.csv");
  EXPECT_TRUE(f.good()) << base_dir;
  std::set<std::uint64_t> ids;
  std::string line;
  std::getline(f, line);
  while (std::getline(f, line)) {
    std::vector<std::string> v;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) v.push_back(x);
    if (v.size() == 7 && std::stoi(v[1]) == robot && (v[6] == "new")) ids.insert(std::stoull(v[2]));
  }
  return ids;
}

/// Runs `gmmx team` with the given options; returns its exit status and leaves its outputs in dir.
int run_team(const std::string& dir, int domain, const std::string& options, std::string* log = nullptr) {
  const std::string cmd = "timeout -k 10 400 " + std::string(GMMX_CLI) + " --threads=1 team --world=cave --out=" + dir +
                          " --domain=" + std::to_string(domain) + " --no-plots " + options + " 2>&1";
  std::string out;
  const int rc = test::run_command(cmd, &out);
  if (log) *log = out;
  return rc;
}

/// Every keyframe a robot published reached the base station, byte for byte.
void expect_base_has_everything(const fs::path& dir, const std::string& base, int robot) {
  const fs::path r = dir / ("robot_" + std::to_string(robot));
  EXPECT_EQ(read_bytes(dir / base / ("robot_" + std::to_string(robot) + ".gmmx")), read_bytes(r / "published.gmmx"))
      << base << " robot " << robot;
  const nlohmann::json s = read_json(dir / base / "summary.json");
  EXPECT_EQ(s["robots"][std::to_string(robot)]["keyframes"].get<std::size_t>(), published_ids(r).size());
  EXPECT_TRUE(s["robots"][std::to_string(robot)]["missing"].empty());
}

TEST(Team, TwoRobotsShareTheirMapsAndTheBaseHoldsEveryKeyframe) {
  const std::string dir = test::temp_dir("team_clean");
  std::string log;
  ASSERT_EQ(run_team(dir, domain_for(0), "--robots=2 --starts=0,1 --duration=15", &log), 0) << log;
  const nlohmann::json report = read_json(fs::path(dir) / "report.json");
  EXPECT_TRUE(report["ok"].get<bool>());
  EXPECT_EQ(report["collisions_with_world"].get<int>(), 0);
  for (int k = 0; k < 2; ++k) {
    const nlohmann::json me = read_json(fs::path(dir) / ("robot_" + std::to_string(k)) / "team.json");
    const nlohmann::json peer = read_json(fs::path(dir) / ("robot_" + std::to_string(1 - k)) / "team.json");
    EXPECT_GE(me["keyframes_published"].get<std::size_t>(), 2u);
    // Each robot holds all of its peer's keyframes: merged into its map during the run, the last
    // ones after it (while lingering).
    EXPECT_EQ(me["keyframes_merged"].get<std::size_t>() + me["keyframes_received_after_run"].get<std::size_t>(),
              peer["keyframes_published"].get<std::size_t>());
    EXPECT_GT(me["keyframes_merged"].get<std::size_t>(), 0u);
    expect_base_has_everything(dir, "base", k);
  }
  const nlohmann::json base = read_json(fs::path(dir) / "base" / "summary.json");
  EXPECT_EQ(base["duplicates_received"].get<std::size_t>(), 0u);
  EXPECT_TRUE(fs::exists(fs::path(dir) / "base" / "map.bt"));
  EXPECT_TRUE(fs::exists(fs::path(dir) / "base" / "map_cloud.ply"));
  EXPECT_TRUE(fs::exists(fs::path(dir) / "base" / "coverage.csv"));
  EXPECT_GT(base["map"]["coverage_end"].get<double>(), 0.0);
}

TEST(Team, DroppedDuplicatedAndReorderedMessagesStillDeliverEveryKeyframeOnce) {
  const std::string dir = test::temp_dir("team_faults");
  std::string log;
  ASSERT_EQ(run_team(dir, domain_for(1),
                     "--robots=2 --starts=0,1 --duration=25 --drop-rate=0.4 --duplicate-rate=0.4 --reorder-window=3", &log),
            0)
      << log;
  std::size_t dropped = 0, answered = 0;
  for (int k = 0; k < 2; ++k) {
    const nlohmann::json me = read_json(fs::path(dir) / ("robot_" + std::to_string(k)) / "team.json");
    dropped += me["keyframes_dropped_injected"].get<std::size_t>();
    answered += me["resends_answered"].get<std::size_t>();
    expect_base_has_everything(dir, "base", k);
  }
  EXPECT_GT(dropped, 0u);   // the faults happened ...
  EXPECT_GT(answered, 0u);  // ... and the gaps were closed by resends
  const nlohmann::json base = read_json(fs::path(dir) / "base" / "summary.json");
  EXPECT_GT(base["duplicates_received"].get<std::size_t>(), 0u);
  EXPECT_EQ(base["conflicts_received"].get<std::size_t>(), 0u);
}

TEST(Team, AKilledRobotAndARestartedBaseLoseNothingAndGiveTheFaultFreeGrid) {
  const std::string dir = test::temp_dir("team_kill");
  std::string log;
  // The base station is killed at 4 s and back at 7 s (the robots' durable history refills it);
  // robot 1 is killed at 13 s; base_reference runs throughout.
  ASSERT_EQ(run_team(dir, domain_for(2),
                     "--robots=2 --starts=0,1 --duration=18 --reference-base --base-restart=4:7 --kill=1:13", &log),
            0)
      << log;
  const fs::path d(dir);
  expect_base_has_everything(dir, "base", 0);
  expect_base_has_everything(dir, "base_reference", 0);
  const std::set<std::uint64_t> killed = published_ids(d / "robot_1");
  EXPECT_GE(killed.size(), 2u);
  EXPECT_EQ(base_ids(d / "base", 1), killed);
  EXPECT_EQ(base_ids(d / "base_reference", 1), killed);
  const nlohmann::json a = read_json(d / "base" / "summary.json");
  const nlohmann::json b = read_json(d / "base_reference" / "summary.json");
  EXPECT_EQ(a["keyframes"], b["keyframes"]);
  EXPECT_EQ(a["map"]["grid_digest"], b["map"]["grid_digest"]);
  const nlohmann::json report = read_json(d / "report.json");
  EXPECT_TRUE(report["robot_runs"][1]["killed"].get<bool>());
  EXPECT_EQ(report["robot_runs"][0]["exit"].get<int>(), 0);
  // The restarted station (its arrivals.csv is its own) received, within its first seconds, keyframe
  // 0 of each robot: written at the start, before the station came back, so from the durable history.
  std::ifstream arrivals(d / "base" / "arrivals.csv");
  std::string line;
  std::getline(arrivals, line);
  std::set<std::string> early_zeros;
  while (std::getline(arrivals, line)) {
    std::vector<std::string> v;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) v.push_back(x);
    if (v.size() == 7 && std::stod(v[0]) < 5.0 && v[2] == "0") early_zeros.insert(v[1]);
  }
  EXPECT_EQ(early_zeros, (std::set<std::string>{"0", "1"}));
}

TEST(Team, ALateRobotReceivesTheTeamsHistory) {
  const std::string dir = test::temp_dir("team_late");
  std::string log;
  ASSERT_EQ(run_team(dir, domain_for(3), "--robots=2 --starts=0,1 --duration=12 --late=1:10", &log), 0) << log;
  const fs::path d(dir);
  const nlohmann::json late = read_json(d / "robot_1" / "team.json");
  const double joined = late["start_epoch_s"].get<double>();
  // robot 0's keyframes written before robot 1 existed reach it through the durable history.
  std::ifstream f(d / "robot_0" / "published.csv");
  std::string line;
  std::getline(f, line);
  std::size_t before = 0;
  while (std::getline(f, line)) {
    const double epoch = std::stod(line.substr(line.rfind(',') + 1));
    before += epoch < joined ? 1 : 0;
  }
  EXPECT_GE(before, 2u);
  EXPECT_GE(late["keyframes_merged"].get<std::size_t>(), before);
  const nlohmann::json early = read_json(d / "robot_0" / "team.json");
  EXPECT_EQ(late["keyframes_merged"].get<std::size_t>() + late["keyframes_received_after_run"].get<std::size_t>(),
            early["keyframes_published"].get<std::size_t>());
  expect_base_has_everything(dir, "base", 0);
  expect_base_has_everything(dir, "base", 1);
}

TEST(Team, AGoneRobotsKeyframesAreRelayedToARobotJoiningAfterIt) {
  const std::string dir = test::temp_dir("team_relay");
  std::string log;
  // Robot 1 is killed at 9 s, so its durable history leaves with it; robot 0, the lowest id still
  // heard, republishes robot 1's keyframes 5 s later; robot 2 joins at 15 s and must hold them all.
  ASSERT_EQ(run_team(dir, domain_for(6), "--robots=3 --starts=0,1,2 --duration=16 --kill=1:9 --late=2:15", &log), 0)
      << log;
  const fs::path d(dir);
  const std::set<std::uint64_t> gone = published_ids(d / "robot_1");
  ASSERT_GE(gone.size(), 1u);
  const nlohmann::json relay = read_json(d / "robot_0" / "team.json");
  EXPECT_EQ(relay["keyframes_relayed"].get<std::size_t>(), relay["keyframes_held"]["1"].get<std::size_t>());
  EXPECT_EQ(relay["keyframes_held"]["1"].get<std::size_t>(), gone.size());
  const nlohmann::json late = read_json(d / "robot_2" / "team.json");
  EXPECT_EQ(late["keyframes_held"]["1"].get<std::size_t>(), gone.size()) << log;
  // Robot 0 ends at 16 s and leaves 3 s later: robot 2, alone by then, relays robot 0's keyframes
  // (robot 1's it never heard of as a peer: robot 0 had relayed those).
  EXPECT_EQ(late["keyframes_relayed"].get<std::size_t>(), late["keyframes_held"]["0"].get<std::size_t>());
  expect_base_has_everything(dir, "base", 0);
  EXPECT_EQ(base_ids(d / "base", 1), gone);
}

TEST(Team, RobotsStartingCloseKeepTheirSeparation) {
  const std::string dir = test::temp_dir("team_close");
  std::string log;
  // Robot 1 starts 2.75 m behind robot 0, facing the same way (cave start 0 is at 14.75, 24.28, 2.81).
  ASSERT_EQ(run_team(dir, domain_for(4), "--robots=2 --starts=0,0 --start-pose=1:17.5,24.3,2.8,175 --duration=15", &log), 0)
      << log;
  const nlohmann::json report = read_json(fs::path(dir) / "report.json");
  // The nearest approach between a robot and a peer's reported position: never within two vehicle
  // radii (0.5 m, a collision); the separation (2 m) is kept up to the peer state's age (0.5 s at
  // up to ~1 m/s).
  EXPECT_GE(report["min_inter_robot_distance_m"].get<double>(), 1.0);
  EXPECT_EQ(report["collisions_with_world"].get<int>(), 0);
  const nlohmann::json follower = read_json(fs::path(dir) / "robot_1" / "team.json");
  EXPECT_GT(follower["coordination_excluded"].get<std::size_t>(), 0u);  // it had to keep away
}

TEST(Team, BadOptionsAreRefusedWithTheirName) {
  std::string out;
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " team --kill=x:1 --out=" + test::temp_dir("team_bad") + " 2>&1", &out), 0);
  EXPECT_NE(out.find("--kill"), std::string::npos) << out;
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " robot --id=1 --drop-rate=1.5 2>&1", &out), 0);
  EXPECT_NE(out.find("--drop-rate"), std::string::npos) << out;
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " base --domain=300 2>&1", &out), 0);
  EXPECT_NE(out.find("--domain"), std::string::npos) << out;
}

#else

TEST(Team, SkippedWithoutCycloneDds) {
  GTEST_SKIP() << "skipped: gmmx was configured without Cyclone DDS (cyclonedds-dev and cyclonedds-tools absent; "
                  "tools/setup installs them)";
}

#endif

}  // namespace
}  // namespace gmmx
