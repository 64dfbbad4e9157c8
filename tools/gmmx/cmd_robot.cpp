// gmmx robot: one robot of a team (docs/team.md): the onboard module on its own simulated vehicle
// and LiDAR in a shared world, its keyframes and state on DDS, its peers' keyframes merged into its
// map, coordinated with its peers' reported states.
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "pipeline/config/config_fields.h"
#include "pipeline/explore/explorer.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/team/dds/team_robot.h"
#include "tools/gmmx/cli.h"
#include "tools/gmmx/config_option.h"

namespace gmmx::cli {
namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop.store(true); }

struct RobotArgs {
  std::uint32_t id = 0;
  std::string world = "cave";
  int start = 0;
  std::string start_pose;
  double duration_s = 300.0;
  std::uint64_t seed = 1;
  std::string out = "out/robot";
  std::string bounds;
  std::string after_complete = "stop";
  team::TeamRobotConfig team;
};

const Command kRobot{
    "robot", "one robot of a team: explore a simulated world, sharing GMM keyframes and state over DDS",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto a = std::make_shared<RobotArgs>();
      sub.add_option("--id", a->team.robot_id, "robot id (0 .. 2^20 - 1), unique in the team")->required();
      sub.add_option("--world", a->world, "built-in world (see `gmmx worlds`) or a mesh file")->capture_default_str();
      sub.add_option("--start", a->start, "index of one of the world's declared start poses")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--start-pose", a->start_pose, "x,y,z,yaw_deg: any start pose (overrides --start)");
      sub.add_option("--duration", a->duration_s, "simulated seconds")->check(positive_number())->capture_default_str();
      sub.add_option("--seed", a->seed, "seed of the LiDAR noise, EM initialisation and resampling")->capture_default_str();
      sub.add_option("--out", a->out, "output directory")->capture_default_str();
      sub.add_option("--bounds", a->bounds, "xmin,ymin,zmin,xmax,ymax,zmax: the exploration bounds (default: the world's box)");
      sub.add_option("--after-complete", a->after_complete, "once no reachable frontier is left: stop, return or continue")
          ->check(CLI::IsMember({"stop", "return", "continue"}))
          ->capture_default_str();
      sub.add_option("--domain", a->team.domain, "DDS domain id")->check(CLI::Range(0, 232))->capture_default_str();
      sub.add_option("--rate", a->team.rate, "simulated seconds per wall second (0: unpaced)")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--linger", a->team.linger_s, "wall seconds on the bus after the run, answering resend requests")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--separation", a->team.coordination.separation_m, "minimum distance kept from peers and their paths, m")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--spread-radius", a->team.coordination.spread_radius_m,
                     "endpoints within this of a peer's position or goal are penalised, m")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--spread-penalty", a->team.coordination.spread_penalty_nats, "that penalty at distance 0, nats")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--drop-rate", a->team.faults.drop_rate, "fault: share of keyframe and state publications not sent")
          ->check(CLI::Range(0.0, 0.99))
          ->capture_default_str();
      sub.add_option("--duplicate-rate", a->team.faults.duplicate_rate, "fault: share of keyframe publications sent twice")
          ->check(CLI::Range(0.0, 0.99))
          ->capture_default_str();
      sub.add_option("--reorder-window", a->team.faults.reorder_window, "fault: keyframe publications shuffled within this window")
          ->check(CLI::Range(0, 1000))
          ->capture_default_str();
      sub.add_option("--fault-seed", a->team.faults.seed, "seed of the injected faults")->capture_default_str();
      auto config_file = std::make_shared<ConfigFileOption>(sub);
      return [a, config_file, &globals] {
        explore::ExplorerConfig config;
        config_file->load(config);
        const auto given = [&](const char* name) { return config_file->given(name); };
        if (given("--duration")) config.duration_s = a->duration_s;
        if (given("--seed")) config.seed = a->seed;
        if (given("--bounds")) config.bounds = explore::parse_bounds(a->bounds);
        if (given("--after-complete")) config.after_complete = explore::parse_after_complete(a->after_complete);
        if (config.onboard.mode != onboard::MapMode::Mcg)
          throw std::invalid_argument("gmmx robot: the team shares GMM keyframes; the config's mode must be mcg");

        rt::Runtime runtime(globals.runtime_options());
        const sim::World world = sim::load_world(a->world, config.seed);
        const sim::StartPose start = resolve_start(world, a->start_pose, a->start);
        config.start_index = a->start_pose.empty() ? a->start : -1;
        if (config_file->dump(config)) return 0;

        std::signal(SIGTERM, on_signal);
        std::signal(SIGINT, on_signal);
        explore::Explorer explorer(runtime, world, start, config);
        RunRecorder recorder(a->out);
        io::write_file_bytes((std::filesystem::path(a->out) / "config.json").string(), config::dump(explorer.config()));
        team::TeamRobot robot(a->team, a->out, &g_stop);
        explorer.set_observer(robot.observer());
        explorer.set_hooks(robot.hooks());
        const RunSummary summary = explorer.run(&recorder);
        robot.finish();
        nlohmann::json j = robot.summary();
        j["collisions"] = summary.collisions;
        j["min_clearance_m"] = summary.min_clearance_m;
        j["duration_s"] = summary.duration_s;
        j["wall_s"] = summary.wall_s;
        j["stopped"] = g_stop.load();
        recorder.write_file("team.json", j.dump(2) + "\n");
        if (!globals.quiet)
          std::printf("robot %u: %.0f s simulated in %.1f s wall, %llu keyframes published (%llu B), %zu merged from "
                      "peers, collisions %d\n",
                      a->team.robot_id, summary.duration_s, summary.wall_s,
                      static_cast<unsigned long long>(j["keyframes_published"].get<std::uint64_t>()),
                      static_cast<unsigned long long>(j["bytes_published"].get<std::uint64_t>()),
                      j["keyframes_merged"].get<std::size_t>(), summary.collisions);
        return summary.collisions == 0 ? 0 : 3;
      };
    }};

}  // namespace
}  // namespace gmmx::cli
