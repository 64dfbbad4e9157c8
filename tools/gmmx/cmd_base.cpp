// gmmx base: the team's base station (docs/team.md): every robot's keyframes from DDS, kept by
// (robot id, keyframe id), written as the merged map (map.gmmx, map.bt, map_cloud.ply), per-robot
// maps and bytes, and the team's coverage over time.
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"
#include "pipeline/map/gmm_sampling.h"
#include "pipeline/map/octomap_export.h"
#include "pipeline/replay/map_run.h"
#include "pipeline/sim/reachable.h"
#include "pipeline/sim/world.h"
#include "pipeline/team/dds/base_station.h"
#include "pipeline/team/team_map.h"
#include "tools/gmmx/cli.h"

namespace gmmx::cli {
namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop.store(true); }

struct BaseArgs {
  team::BaseStationConfig station;
  std::string out = "out/base";
  std::string world;
  std::string starts = "0";
  std::string box;
  float resolution_m = 0.2f;
  double coverage_period_s = 5.0;
  std::size_t cloud_points = 200000;
  std::uint64_t seed = 1;
};

std::vector<int> parse_indices(const std::string& text, const std::string& option) {
  std::vector<int> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    int v = -1;
    try {
      v = std::stoi(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size() || v < 0) throw std::invalid_argument(option + ": '" + item + "' is not a start index");
    out.push_back(v);
  }
  if (out.empty()) throw std::invalid_argument(option + ": no start index");
  return out;
}

/// Writes the map products of the store into out; returns their description for summary.json.
nlohmann::json write_products(rt::Runtime& runtime, const team::KeyframeStore& store, const BaseArgs& a) {
  namespace fs = std::filesystem;
  const fs::path out(a.out);
  nlohmann::json j;
  const std::vector<Keyframe> keyframes = store.keyframes();
  save_map((out / "map.gmmx").string(), keyframes);
  // Each robot's keyframe messages as received, in id order (byte-comparable with the robot's
  // published.gmmx).
  std::ofstream robots_csv(out / "robots.csv");
  robots_csv << "robot_id,keyframes,payload_bytes\n";
  for (std::uint32_t r : store.robots()) {
    std::string bytes;
    for (const auto& [key, e] : store.entries())
      if (key.first == r) bytes.append(e.message.payload.begin(), e.message.payload.end());
    io::write_file_bytes((out / ("robot_" + std::to_string(r) + ".gmmx")).string(), bytes);
    robots_csv << r << "," << store.count(r) << "," << store.payload_bytes(r) << "\n";
  }
  if (!robots_csv) throw std::runtime_error("cannot write " + (out / "robots.csv").string());
  if (keyframes.empty()) return j;

  const GmmMap map = team::team_map(store);
  std::optional<sim::World> world;
  if (!a.world.empty()) world = sim::load_world(a.world, a.seed);
  const Box box = !a.box.empty() ? parse_box(a.box)
                  : world        ? world->bounds
                                 : replay::map_extent(map, SensorModel{}.r_max_m, a.resolution_m);
  const LocalGrid grid = team::reconstruct_team_map(runtime, map, box, a.resolution_m, a.seed);
  char digest[32];
  std::snprintf(digest, sizeof digest, "%016llx", static_cast<unsigned long long>(team::grid_digest(grid)));
  j["grid_digest"] = digest;
  j["box"] = {box.min.x(), box.min.y(), box.min.z(), box.max.x(), box.max.y(), box.max.z()};
  j["resolution_m"] = a.resolution_m;
  j["leaves"] = write_octomap((out / "map.bt").string(), grid.view(), SensorModel{});
  write_map_cloud(runtime, keyframes, a.cloud_points, a.seed, (out / "map_cloud.ply").string());
  if (world) {
    // The coverage ground truth: the free space reachable from the team's starts inside the box.
    auto region = std::make_shared<CellSet>();
    for (int s : parse_indices(a.starts, "--starts")) {
      if (s >= static_cast<int>(world->starts.size()))
        throw std::invalid_argument("--starts: world " + world->name + " has " + std::to_string(world->starts.size()) + " start poses");
      sim::ReachableQuery q;
      q.start_m = world->starts[static_cast<std::size_t>(s)].position_m.cast<float>();
      q.bounds = box;
      q.resolution_m = a.resolution_m;
      const sim::Reachable r = sim::reachable_cached(runtime, world->mesh, q);
      r.cells.for_each([&](const Eigen::Vector3i& key) { region->insert(key); });
    }
    const auto samples = team::coverage_over_time(runtime, store, *region, box, a.resolution_m, a.coverage_period_s, a.seed);
    std::ostringstream csv;
    csv << "t_s,keyframes,coverage\n";
    for (const auto& s : samples) csv << s.t_s << "," << s.keyframes << "," << s.coverage << "\n";
    io::write_file_bytes((out / "coverage.csv").string(), csv.str());
    j["reachable_m3"] = static_cast<double>(region->count()) * std::pow(static_cast<double>(a.resolution_m), 3);
    j["coverage_end"] = samples.back().coverage;
    nlohmann::json levels = nlohmann::json::object();
    for (double level : {0.5, 0.8, 0.9, 0.95, 0.99}) {
      double t = -1.0;
      for (const auto& s : samples)
        if (s.coverage >= level) {
          t = s.t_s;
          break;
        }
      levels[std::to_string(static_cast<int>(level * 100))] = t;
    }
    j["time_to_coverage_s"] = levels;
  }
  return j;
}

const Command kBase{
    "base", "the team's base station: receive every robot's keyframes over DDS and write the merged map",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto a = std::make_shared<BaseArgs>();
      sub.add_option("--domain", a->station.domain, "DDS domain id")->check(CLI::Range(0, 232))->capture_default_str();
      sub.add_option("--out", a->out, "output directory")->capture_default_str();
      sub.add_option("--robots", a->station.expected_robots,
                     "stop once this many robots have finished and every keyframe they published is here (0: run "
                     "until SIGTERM/SIGINT or --timeout)")
          ->check(CLI::Range(0, 1 << 20))
          ->capture_default_str();
      sub.add_option("--timeout", a->station.timeout_s, "wall seconds before stopping (0: none)")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--settle", a->station.settle_s, "wall seconds to wait once complete")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--world", a->world, "the robots' world: its box for map.bt and the coverage ground truth");
      sub.add_option("--starts", a->starts, "the robots' start indices: coverage counts the free space reachable from them")
          ->capture_default_str();
      sub.add_option("--box", a->box, "xmin,ymin,zmin,xmax,ymax,zmax of map.bt (default: the world's box, else the map's extent)");
      sub.add_option("--resolution", a->resolution_m, "voxel edge of map.bt and of the coverage, m")
          ->check(positive_number())
          ->capture_default_str();
      sub.add_option("--coverage-period", a->coverage_period_s, "coverage.csv's step, s of keyframe time")
          ->check(positive_number())
          ->capture_default_str();
      sub.add_option("--cloud-points", a->cloud_points, "points of map_cloud.ply (0: none)")->capture_default_str();
      sub.add_option("--seed", a->seed, "seed of the resampling")->capture_default_str();
      return [a, &globals] {
        std::filesystem::create_directories(a->out);
        std::signal(SIGTERM, on_signal);
        std::signal(SIGINT, on_signal);
        rt::Runtime runtime(globals.runtime_options());
        team::BaseStation station(a->station, a->out, &g_stop);
        const std::string ended = station.run();
        nlohmann::json j = station.summary();
        j["ended"] = ended;
        j["map"] = write_products(runtime, station.store(), *a);
        io::write_file_bytes((std::filesystem::path(a->out) / "summary.json").string(), j.dump(2) + "\n");
        if (!globals.quiet)
          std::printf("base: %zu keyframes from %zu robots (%s), outputs in %s\n", station.store().size(),
                      station.store().robots().size(), ended.c_str(), a->out.c_str());
        return 0;
      };
    }};

}  // namespace
}  // namespace gmmx::cli
