// gmmx explore: one closed-loop exploration run in a simulated world (MCG or OG mode), and
// gmmx profile: the per-stage table of a finished run.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "pipeline/config/config_fields.h"
#include "pipeline/explore/explorer.h"
#include "pipeline/explore/link_quality.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/gmm_sampling.h"
#include "tools/gmmx/cli.h"
#include "tools/gmmx/config_option.h"
#include "tools/gmmx/paths.h"

namespace gmmx::cli {
namespace {

std::string human_bytes(double b) {
  char buf[32];
  if (b >= 1e9)
    std::snprintf(buf, sizeof buf, "%.2f GB", b / 1e9);
  else if (b >= 1e6)
    std::snprintf(buf, sizeof buf, "%.2f MB", b / 1e6);
  else if (b >= 1e3)
    std::snprintf(buf, sizeof buf, "%.1f kB", b / 1e3);
  else
    std::snprintf(buf, sizeof buf, "%.0f B", b);
  return buf;
}

struct ExploreArgs {
  std::string world = "cave";
  std::string mode = "mcg";
  std::string planner = "csqmi";
  double duration_s = 300.0;
  std::uint64_t seed = 1;
  int start = 0;
  std::string start_pose;
  std::string out = "out/explore";
  bool realtime = false;
  bool plots = true;
  std::size_t cloud_points = 1000000;
  std::string non_keyframes = "raw";
  std::string reconstruction = "clamped";
  std::string frontier = "";
  std::string global_frontiers = "always";
  std::string bounds;
  std::string after_complete = "stop";
  std::string link = "v2";
  double link_rate_bps = 0.0;
  double link_novelty = 0.0;
  std::string link_out;
  std::string link_coding;
  bool link_quality = false;
};

void write_outputs(const explore::Explorer& ex, const RunRecorder& recorder, const ExploreArgs& args,
                   rt::Runtime& runtime, bool quiet) {
  const std::string& out = recorder.dir();
  namespace fs = std::filesystem;
  const auto& keyframes = ex.gmm_map().keyframes();
  if (!keyframes.empty()) {
    save_map((fs::path(out) / "map.gmmx").string(), keyframes);
    std::vector<SampleSource> sources;
    for (const auto& kf : keyframes) sources.push_back({&kf.occupied, keyframe_stream(kf.id, false)});
    if (args.cloud_points > 0) {
      io::PointCloud cloud;
      cloud.points = sample_gmms(runtime, sources, args.cloud_points, args.seed).points;
      io::write_point_cloud((fs::path(out) / "map_cloud.ply").string(), cloud);
    }
  }
  if (ex.og_map().global().known_cells() > 0) {
    std::vector<Eigen::Vector3f> occupied;
    const float threshold = ex.local_grid().occupied_threshold_log_odds();
    ex.og_map().global().for_each_known([&](const Eigen::Vector3i& key, float l) {
      if (l > threshold) occupied.push_back(ex.og_map().global().center_of(key));
    });
    io::PointCloud cloud;
    cloud.points.resize(3, static_cast<Eigen::Index>(occupied.size()));
    for (std::size_t i = 0; i < occupied.size(); ++i) cloud.points.col(static_cast<Eigen::Index>(i)) = occupied[i];
    io::write_point_cloud((fs::path(out) / "og_voxels.ply").string(), cloud);
  }
  {
    std::ostringstream ledger;
    ex.ledger().write_csv(ledger);
    recorder.write_file("ledger.csv", ledger.str());
  }
  {
    std::ostringstream link_csv;
    link_csv << "sent_t,delivered_t,kind,version,id,bytes\n";
    for (const auto& r : ex.link_log())
      link_csv << r.sent_t << ',' << r.delivered_t << ',' << link::to_string(r.kind) << ',' << r.version << ',' << r.id << ','
               << r.bytes << '\n';
    recorder.write_file("link.csv", link_csv.str());
  }
  recorder.write_file("profile.txt", runtime.profiler().table());
  if (args.plots) {
    const std::string script = scripts_dir() + "/plot_run.py";
    if (!fs::exists(script) || !fs::exists("/usr/bin/python3")) {
      if (!quiet) std::fprintf(stderr, "gmmx: plots skipped (%s or /usr/bin/python3 not found)\n", script.c_str());
    } else {
      const std::string cmd = "/usr/bin/python3 '" + script + "' '" + out + "'" + (quiet ? " > /dev/null" : "");
      if ((std::fflush(stdout), std::system(cmd.c_str())) != 0 && !quiet)
        std::fprintf(stderr, "gmmx: plotting failed (is python3-matplotlib installed? tools/setup installs it)\n");
    }
  }
}

const Command kExplore{
    "explore", "run one simulated exploration (MCG or OG mapping) and write its trajectory, metrics and maps",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto args = std::make_shared<ExploreArgs>();
      sub.add_option("--world", args->world, "built-in world (see `gmmx worlds`) or a mesh file (.obj/.ply)")
          ->capture_default_str();
      sub.add_option("--mode", args->mode, "mcg (GMM map, the paper's method) or og (occupancy-grid baseline)")
          ->check(CLI::IsMember({"mcg", "og"}))
          ->capture_default_str();
      sub.add_option("--planner", args->planner,
                     "csqmi (the paper's I + alpha V) or nearest-frontier (the classical baseline: fly to the nearest "
                     "reachable frontier)")
          ->check(CLI::IsMember({"csqmi", "nearest-frontier"}))
          ->capture_default_str();
      sub.add_option("--duration", args->duration_s, "simulated seconds")->check(positive_number())->capture_default_str();
      sub.add_option("--seed", args->seed, "seed of the LiDAR noise, EM initialisation and resampling")->capture_default_str();
      sub.add_option("--start", args->start, "index of one of the world's declared start poses")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--start-pose", args->start_pose, "x,y,z,yaw_deg: any start pose (overrides --start)");
      sub.add_option("--out", args->out, "output directory")->capture_default_str();
      sub.add_flag("--realtime", args->realtime, "follow the wall clock, mapping and planning concurrently");
      sub.add_flag("!--no-plots", args->plots, "do not run tools/scripts/plot_run.py at the end");
      sub.add_option("--cloud-points", args->cloud_points, "points of the resampled map cloud (map_cloud.ply; 0: none)")
          ->capture_default_str();
      sub.add_option("--non-keyframes", args->non_keyframes, "MCG: how scans that are not keyframes reach the local grid")
          ->check(CLI::IsMember({"raw", "fit", "skip"}))
          ->capture_default_str();
      sub.add_option("--reconstruction", args->reconstruction,
                     "MCG: log-odds of local-grid cells rebuilt from GMMs: clamped (the map's classification at the "
                     "clamps) or observation (one sensor-model update, the literal Sec. IV-B)")
          ->check(CLI::IsMember({"clamped", "observation"}))
          ->capture_default_str();
      sub.add_option("--frontier", args->frontier, "frontier distance metric: euclidean or geodesic (default: the planner's)")
          ->check(CLI::IsMember({"euclidean", "geodesic"}));
      sub.add_option("--global-frontiers", args->global_frontiers,
                     "global frontier memory: off (the paper's local frontiers only), fallback (when the local grid has "
                     "none) or always")
          ->check(CLI::IsMember({"off", "fallback", "always"}))
          ->capture_default_str();
      sub.add_option("--bounds", args->bounds,
                     "xmin,ymin,zmin,xmax,ymax,zmax: the exploration bounds, a geofence (default: the world's box)");
      sub.add_option("--after-complete", args->after_complete,
                     "once no reachable frontier is left: stop the run, return to the start, or continue")
          ->check(CLI::IsMember({"stop", "return", "continue"}))
          ->capture_default_str();
      sub.add_option("--link", args->link, "keyframe format on the link: v2 (quantised, entropy-coded) or v1 (10 float32 a "
                                           "component)")
          ->check(CLI::IsMember({"v1", "v2"}))
          ->capture_default_str();
      sub.add_option("--link-rate", args->link_rate_bps, "link capacity in bit/s: messages queue, keyframes first (0: unlimited)")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--link-novelty", args->link_novelty,
                     "drop components within this Hellinger distance of one already sent (0: off; docs/map.md)")
          ->check(CLI::Range(0.0, 1.0))
          ->capture_default_str();
      sub.add_option("--link-coding", args->link_coding,
                     "v2 quantisation: mean_m,log_sd,ratio,weight_bits[,ratio_floor_m] for both mixtures, or OCC/FREE "
                     "(default: docs/link.md)");
      sub.add_flag("--link-quality", args->link_quality,
                   "at the end, score the base station's map and the onboard map against the world (summary.json link.quality)");
      sub.add_option("--link-out", args->link_out,
                     "write every message as it arrives to this file or FIFO (`gmmx receive` reads it; a FIFO blocks until "
                     "its reader opens it)");
      auto config_file = std::make_shared<ConfigFileOption>(sub);
      return [args, config_file, &globals] {
        // The config: defaults, then --config, then the options given (config_option.h).
        explore::ExplorerConfig config;
        config_file->load(config);
        const auto given = [&](const char* name) { return config_file->given(name); };
        if (given("--mode")) config.onboard.mode = onboard::parse_mode(args->mode);
        if (given("--duration")) config.duration_s = args->duration_s;
        if (given("--seed")) config.seed = args->seed;
        if (given("--non-keyframes")) config.onboard.non_keyframes = onboard::parse_non_keyframes(args->non_keyframes);
        if (given("--reconstruction")) config.onboard.reconstruction = parse_reconstruction_certainty(args->reconstruction);
        planner::PlannerConfig& pc = config.onboard.planner;
        if (given("--planner")) pc.objective = planner::parse_planner_objective(args->planner);
        if (given("--frontier")) pc.frontier_metric = planner::parse_frontier_metric(args->frontier);
        if (given("--global-frontiers"))
          pc.global_frontiers.mode = planner::parse_global_frontier_mode(args->global_frontiers);
        if (given("--bounds")) config.bounds = explore::parse_bounds(args->bounds);
        if (given("--after-complete")) config.after_complete = explore::parse_after_complete(args->after_complete);
        if (given("--link")) config.link_version = args->link == "v1" ? link::kVersion : link::kVersion2;
        if (given("--link-rate")) config.link_rate_bps = args->link_rate_bps;
        if (given("--link-novelty")) config.link_novelty.max_hellinger = args->link_novelty;
        if (given("--link-coding")) config.link_coding = explore::parse_coding(args->link_coding);
        if (args->link_quality) config.link_quality = true;
        args->seed = config.seed;  // the world and the map cloud use the run's seed too

        rt::Runtime runtime(globals.runtime_options());
        const sim::World world = sim::load_world(args->world, args->seed);
        const sim::StartPose start = resolve_start(world, args->start_pose, args->start);
        config.start_index = args->start_pose.empty() ? args->start : -1;
        if (config_file->dump(config)) return 0;

        explore::Explorer explorer(runtime, world, start, config);
        std::unique_ptr<std::FILE, int (*)(std::FILE*)> link_out(nullptr, &std::fclose);
        if (!args->link_out.empty()) {
          link_out.reset(std::fopen(args->link_out.c_str(), "wb"));
          if (!link_out) throw std::runtime_error("--link-out: cannot open " + args->link_out + " for writing");
          explorer.set_delivery_observer([&](const link::QueuedMessage& m) {
            if (std::fwrite(m.bytes.data(), 1, m.bytes.size(), link_out.get()) != m.bytes.size() || std::fflush(link_out.get()) != 0)
              throw std::runtime_error("--link-out: writing " + args->link_out + " failed");
          });
        }
        RunRecorder recorder(args->out);
        io::write_file_bytes((std::filesystem::path(args->out) / "config.json").string(), config::dump(explorer.config()));
        const bool tty = isatty(fileno(stderr)) != 0;
        const bool quiet = globals.quiet;
        int last_decile = -1;
        auto progress = [&](const explore::Progress& p) {
          if (quiet) return;
          const double frac = std::min(1.0, p.t / p.duration_s);
          if (tty) {
            const int width = 30;
            const int filled = static_cast<int>(frac * width);
            std::fprintf(stderr, "\r[%.*s%*s] %6.0f/%.0f s  explored %7.1f m3  H %.4g nats  sent %s   ", filled,
                         "##############################", width - filled, "", p.t, p.duration_s, p.explored_m3,
                         p.entropy_nats, human_bytes(static_cast<double>(p.bytes_sent)).c_str());
          } else if (static_cast<int>(frac * 10) > last_decile) {
            last_decile = static_cast<int>(frac * 10);
            std::fprintf(stderr, "%3d%%  t=%.0f s  explored %.1f m3  H %.4g nats  sent %s\n", last_decile * 10, p.t,
                         p.explored_m3, p.entropy_nats, human_bytes(static_cast<double>(p.bytes_sent)).c_str());
          }
        };
        const RunSummary summary = args->realtime ? explorer.run_realtime(&recorder, progress) : explorer.run(&recorder, progress);
        if (tty && !quiet) std::fprintf(stderr, "\n");
        write_outputs(explorer, recorder, *args, runtime, quiet);
        std::printf("%s (%s) exploration of %s from %s: %.0f s simulated in %.1f s wall (%s)\n", summary.mode.c_str(),
                    summary.planner.c_str(), world.name.c_str(), start.name.c_str(), summary.duration_s, summary.wall_s, summary.backend.c_str());
        std::printf("  entropy %.6g -> %.6g nats, explored %.1f m3, travelled %.1f m\n", summary.entropy_start_nats,
                    summary.entropy_end_nats, summary.explored_m3, summary.distance_travelled_m);
        std::printf("  sent %s (%llu keyframes), raw scans would be %s\n",
                    human_bytes(static_cast<double>(summary.bytes_sent)).c_str(),
                    static_cast<unsigned long long>(summary.keyframes),
                    human_bytes(static_cast<double>(summary.bytes_raw)).c_str());
        const auto& ls = summary.link;
        std::printf("  link: keyframes in v%d, mean %.0f bit/s", ls.at("keyframe_version").get<int>(),
                    ls.at("mean_rate_bps").get<double>());
        if (args->link_rate_bps > 0.0)
          std::printf("; at %.0f bit/s keyframe latency p50 %.1f s, p95 %.1f s, %s still queued at the end", args->link_rate_bps,
                      ls.at("keyframe_latency_p50_s").get<double>(), ls.at("keyframe_latency_p95_s").get<double>(),
                      human_bytes(static_cast<double>(ls.at("bytes_queued_at_end").get<std::uint64_t>())).c_str());
        std::printf("\n");
        if (args->link_rate_bps > 0.0)
          std::printf("  base station behind by p50 %.1f s, p95 %.1f s (time since the oldest keyframe still on the link was sent)\n",
                      ls.at("base_station_behind_p50_s").get<double>(), ls.at("base_station_behind_p95_s").get<double>());
        if (const auto& q = ls.at("quality"); q.is_object())
          std::printf("  against the world: onboard (v1) AUC %.4f, entropy reduction %.4g nats; base station AUC %.4f, %.4g nats\n",
                      q.at("onboard").at("auc").get<double>(), q.at("onboard").at("entropy_reduction_nats").get<double>(),
                      q.at("base_station").at("auc").get<double>(), q.at("base_station").at("entropy_reduction_nats").get<double>());
        std::printf("  collisions %d, minimum clearance %.2f m, plans %llu (%llu without a feasible action)%s\n",
                    summary.collisions, summary.min_clearance_m, static_cast<unsigned long long>(summary.plans),
                    static_cast<unsigned long long>(summary.plans_stopped), summary.stopped_early ? ", stopped early" : "");
        if (summary.complete_t_s >= 0.0)
          std::printf("  exploration complete at t = %.1f s%s\n", summary.complete_t_s,
                      summary.returned_home ? ", returned to the start" : "");
        std::printf("  outputs in %s\n", args->out.c_str());
        print_profile(globals, runtime);
        return summary.collisions == 0 ? 0 : 3;
      };
    }};

const Command kProfile{"profile", "print the per-stage and per-kernel timing table of a finished run",
                       [](CLI::App& sub, const Globals&) -> std::function<int()> {
                         auto dir = std::make_shared<std::string>();
                         sub.add_option("RUN_DIR", *dir, "output directory of gmmx explore")->required();
                         return [dir] {
                           const std::string path = *dir + "/summary.json";
                           std::ifstream f(path);
                           if (!f) throw std::runtime_error("cannot read " + path);
                           nlohmann::json j;
                           try {
                             f >> j;
                           } catch (const std::exception& e) {
                             throw std::runtime_error(path + ": " + e.what());
                           }
                           double total = 0.0;
                           std::printf("%-22s %8s %11s %11s %12s %7s\n", "stage", "calls", "mean ms", "p95 ms",
                                       "total ms", "share");
                           for (const auto& row : j.at("stage_profile")) total += row.at("total_s").get<double>();
                           for (const auto& row : j.at("stage_profile"))
                             std::printf("%-22s %8llu %11.3f %11.3f %12.3f %6.1f%%\n",
                                         row.at("name").get<std::string>().c_str(),
                                         static_cast<unsigned long long>(row.at("calls").get<std::uint64_t>()),
                                         1e3 * row.at("mean_s").get<double>(), 1e3 * row.at("p95_s").get<double>(),
                                         1e3 * row.at("total_s").get<double>(),
                                         total > 0 ? 100.0 * row.at("total_s").get<double>() / total : 0.0);
                           return 0;
                         };
                       }};

}  // namespace
}  // namespace gmmx::cli
