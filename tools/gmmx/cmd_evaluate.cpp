// gmmx evaluate: the Section VI campaign. Both map modes (and, optionally, the nearest-frontier
// baseline planner beside CSQMI), several start poses, N trials each, run as parallel `gmmx explore`
// processes; then the windowed vs windowless AUC study, the link's rate-distortion sweep
// (pipeline/explore/link_quality.h) and the report (tools/scripts/report.py: markdown + plots with
// the paper's figures beside gmmx's; tools/scripts/plot_rd.py).
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "pipeline/explore/auc_study.h"
#include "pipeline/explore/link_quality.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/sim/lidar.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/world.h"
#include "tools/gmmx/cli.h"
#include "tools/gmmx/paths.h"

extern char** environ;

namespace gmmx::cli {
namespace {

struct EvaluateArgs {
  std::string world = "cave";
  int trials = 10;
  int starts = 3;
  double duration_s = 1500.0;
  std::string out = "out/evaluate";
  std::string modes = "mcg,og";
  std::string planners = "csqmi";
  int jobs = 0;
  std::uint64_t seed = 1;
  bool skip_auc = false;
  std::string after_complete = "continue";
  /// The rate-distortion sweep: v2 codings separated by ';' (link_quality.h's parse_coding).
  /// From near-lossless through the default (the third) to the occupied means at 5 and 10 cm.
  std::string rd_codings =
      "0.001,0.01,0.01,16;0.02,0.05,0.05,12;0.02,0.3,0.3,8,0.05/0.1,0.3,0.3,6,0.1;0.025,0.3,0.3,8,0.05/0.1,0.3,0.3,6,0.1;"
      "0.03,0.2,0.2,8,0.05/0.1,0.3,0.3,6,0.1;0.05,0.2,0.2,8,0.05/0.1,0.3,0.3,6,0.1;0.05,0.2,0.2,8;0.1,0.3,0.3,6,0.1";
  std::string rd_map;  ///< default: the first MCG trial's map.gmmx
  bool rd_only = false;
  bool skip_rd = false;
  bool resume = false;
};

/// Whether DIR/summary.json is a finished trial of exactly this world, method, start, seed,
/// duration and completion rule (--resume keeps it instead of running it again).
bool finished_trial(const std::filesystem::path& dir, const std::string& world, const std::string& mode,
                    const std::string& planner, int start, std::uint64_t seed, double duration_s,
                    const std::string& after_complete) {
  std::ifstream f(dir / "summary.json");
  if (!f) return false;
  try {
    const nlohmann::json s = nlohmann::json::parse(f);
    return s.at("world") == world && s.at("mode") == mode && s.at("planner") == planner && s.at("start") == start &&
           s.at("seed") == seed && s.at("duration_s").get<double>() == duration_s && s.at("after_complete") == after_complete;
  } catch (const std::exception&) {
    return false;  // unreadable or from another version: run it again
  }
}

/// The rate-distortion sweep of one map: DIR/rate_distortion.json and its plot.
void rate_distortion_sweep(rt::Runtime& runtime, const sim::World& world, const EvaluateArgs& args) {
  namespace fs = std::filesystem;
  const std::string map = args.rd_map.empty() ? (fs::path(args.out) / "trials" / "mcg-s0-t0" / "map.gmmx").string() : args.rd_map;
  if (!fs::exists(map)) {
    std::fprintf(stderr, "gmmx: rate-distortion sweep skipped (%s not found)\n", map.c_str());
    return;
  }
  std::vector<link::KeyframeCoding> codings;
  {
    std::stringstream ss(args.rd_codings);
    std::string c;
    while (std::getline(ss, c, ';'))
      if (!c.empty()) codings.push_back(explore::parse_coding(c));
  }
  const auto keyframes = link::load_map(map);
  // The trials' truth: the world's bounds, the free space reachable from the first start.
  const explore::OccupancyTruth truth =
      explore::occupancy_truth(runtime, world.mesh, world.bounds, world.starts.front().position_m.cast<float>(), 0.2f);
  const auto rows = explore::rate_distortion(runtime, truth, keyframes, codings, args.seed);
  nlohmann::json j = {{"map", map}, {"keyframes", keyframes.size()}, {"rows", explore::to_json(rows)}};
  io::write_file_bytes((fs::path(args.out) / "rate_distortion.json").string(), j.dump(2) + "\n");
  std::printf("rate-distortion sweep of %s (%zu keyframes): bits a component, AUC against the world, entropy reduction\n",
              map.c_str(), keyframes.size());
  for (std::size_t r = 0; r < rows.size(); ++r)
    std::printf("  %-40s %6.2f bits  AUC %.4f  %.4g nats  (%zu bytes)\n",
                r == 0 ? "v1" : explore::to_string(rows[r].coding).c_str(), rows[r].bits_per_component, rows[r].quality.auc,
                rows[r].quality.entropy_reduction_nats, rows[r].bytes);
  const std::string script = scripts_dir() + "/plot_rd.py";
  if (fs::exists(script) && fs::exists("/usr/bin/python3")) {
    const std::string cmd = "/usr/bin/python3 '" + script + "' '" + args.out + "'";
    if ((std::fflush(stdout), std::system(cmd.c_str())) != 0) std::fprintf(stderr, "gmmx: the rate-distortion plot failed\n");
  }
}

std::string self_exe() {
  std::error_code ec;
  const auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) throw std::runtime_error("cannot find the gmmx executable: " + ec.message());
  return p.string();
}

pid_t spawn(const std::vector<std::string>& argv, const std::string& log_path) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, argv[0].c_str(), &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw std::runtime_error("cannot start " + argv[0] + ": " + std::strerror(rc));
  return pid;
}

const Command kEvaluate{
    "evaluate", "run the paper's Section VI campaign (MCG vs OG trials, AUC study) and write a report",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto args = std::make_shared<EvaluateArgs>();
      sub.add_option("--world", args->world, "built-in world or mesh file")->capture_default_str();
      sub.add_option("--trials", args->trials, "trials per start pose and method")->check(positive_number())->capture_default_str();
      sub.add_option("--starts", args->starts, "start poses used (the world's first N)")->check(positive_number())->capture_default_str();
      sub.add_option("--duration", args->duration_s, "simulated seconds per trial")->check(positive_number())->capture_default_str();
      sub.add_option("--out", args->out, "output directory")->capture_default_str();
      sub.add_option("--modes", args->modes,
                     "comma-separated methods: mcg, og (with every planner of --planners), mcg-nf, og-nf (with the "
                     "nearest-frontier planner)")
          ->capture_default_str();
      sub.add_option("--planners", args->planners,
                     "comma-separated planners: csqmi, nearest-frontier (each runs with every mode; a method is the "
                     "mode, with -nf for the nearest-frontier planner: mcg, og, mcg-nf, og-nf)")
          ->capture_default_str();
      sub.add_option("--jobs", args->jobs, "trials run at once (default: thread budget / threads per trial)");
      sub.add_option("--seed", args->seed, "seed of the first trial (trial i uses seed + i)")->capture_default_str();
      sub.add_flag("--skip-auc", args->skip_auc, "skip the windowed vs windowless AUC study");
      sub.add_option("--after-complete", args->after_complete,
                     "what a trial does once its exploration is complete (continue: every trial runs for --duration, "
                     "so entropy and bytes compare at the same time)")
          ->check(CLI::IsMember({"stop", "return", "continue"}))
          ->capture_default_str();
      sub.add_option("--rd-codings", args->rd_codings,
                     "link v2 codings of the rate-distortion sweep, ';'-separated: mean_m,log_sd,ratio,weight_bits[,floor_m] "
                     "for both mixtures or OCC/FREE (docs/link.md)")
          ->capture_default_str();
      sub.add_option("--rd-map", args->rd_map, "map of the sweep (default: DIR/trials/mcg-s0-t0/map.gmmx)");
      sub.add_flag("--rd-only", args->rd_only, "only the rate-distortion sweep, on the trials already in --out (or --rd-map)");
      sub.add_flag("--skip-rd", args->skip_rd, "skip the rate-distortion sweep");
      sub.add_flag("--resume", args->resume,
                   "keep the trials in --out that finished with the same world, method, start, seed, duration and "
                   "--after-complete (a campaign cut short goes on where it stopped)");
      return [args, &globals] {
        namespace fs = std::filesystem;
        rt::Runtime runtime(globals.runtime_options());
        const sim::World world = sim::load_world(args->world, 1);
        if (args->starts > static_cast<int>(world.starts.size()))
          throw std::invalid_argument("--starts " + std::to_string(args->starts) + ": world " + world.name + " declares " +
                                      std::to_string(world.starts.size()) + " start poses");
        // Methods, named as report.py names them: every mode of --modes with every planner of
        // --planners; a mode given as mcg-nf or og-nf is that mode with the nearest-frontier planner only.
        struct Method {
          std::string name, mode, planner;
        };
        std::vector<Method> methods;
        {
          std::vector<std::string> planners;
          std::stringstream ps(args->planners);
          for (std::string p; std::getline(ps, p, ',');)
            if (p == "csqmi" || p == "nearest-frontier")
              planners.push_back(p);
            else
              throw std::invalid_argument("--planners: unknown planner '" + p + "' (csqmi or nearest-frontier)");
          if (planners.empty()) throw std::invalid_argument("--planners: no planner given");
          auto add = [&](const std::string& mode, const std::string& planner) {
            const std::string name = planner == "csqmi" ? mode : mode + "-nf";
            for (const auto& m : methods)
              if (m.name == name) return;
            methods.push_back({name, mode, planner});
          };
          std::stringstream ms(args->modes);
          for (std::string m; std::getline(ms, m, ',');) {
            if (m == "mcg" || m == "og") {
              for (const auto& p : planners) add(m, p);
            } else if (m == "mcg-nf" || m == "og-nf") {
              add(m.substr(0, m.size() - 3), "nearest-frontier");
            } else {
              throw std::invalid_argument("--modes: unknown method '" + m + "' (mcg, og, mcg-nf or og-nf)");
            }
          }
          if (methods.empty()) throw std::invalid_argument("--modes: no method given");
        }
        if (args->rd_only) {
          fs::create_directories(args->out);
          rate_distortion_sweep(runtime, world, *args);
          return 0;
        }
        const int budget = runtime.threads().threads();
        const int jobs = args->jobs > 0 ? args->jobs : budget;
        const int threads_per_trial = std::max(1, budget / jobs);
        fs::create_directories(fs::path(args->out) / "trials");

        struct Trial {
          std::string name;
          std::vector<std::string> argv;
        };
        std::deque<Trial> queue;
        std::size_t kept = 0;
        const std::string exe = self_exe();
        // Seed by seed: a campaign cut short holds every start and method for its first seeds.
        for (int i = 0; i < args->trials; ++i)
          for (int k = 0; k < args->starts; ++k)
            for (const auto& m : methods) {
              Trial t;
              t.name = m.name + "-s" + std::to_string(k) + "-t" + std::to_string(i);
              const std::string dir = (fs::path(args->out) / "trials" / t.name).string();
              const std::uint64_t seed = args->seed + static_cast<std::uint64_t>(i);
              if (args->resume && finished_trial(dir, world.name, m.mode, m.planner, k, seed, args->duration_s,
                                                 args->after_complete)) {
                ++kept;
                continue;
              }
              t.argv = {exe, "-q", "--backend", globals.backend, "--threads", std::to_string(threads_per_trial),
                        "explore", "--world", args->world, "--mode", m.mode, "--planner", m.planner,
                        "--start", std::to_string(k),
                        "--seed", std::to_string(seed),
                        "--duration", std::to_string(args->duration_s), "--out", dir, "--no-plots",
                        "--after-complete", args->after_complete,
                        "--cloud-points", "0"};
              queue.push_back(std::move(t));
            }
        const std::size_t total = queue.size();
        std::printf("evaluate: %zu trials of %.0f s on %s, %d at a time with %d thread(s) each", total,
                    args->duration_s, world.name.c_str(), jobs, threads_per_trial);
        if (kept > 0) std::printf(" (%zu finished trials kept)", kept);
        std::printf("\n");
        std::map<pid_t, std::string> running;
        std::size_t finished = 0, failed = 0;
        while (!queue.empty() || !running.empty()) {
          while (!queue.empty() && static_cast<int>(running.size()) < jobs) {
            Trial t = std::move(queue.front());
            queue.pop_front();
            const std::string log = (fs::path(args->out) / "trials" / (t.name + ".log")).string();
            running[spawn(t.argv, log)] = t.name;
          }
          int status = 0;
          const pid_t pid = ::wait(&status);
          if (pid < 0) break;
          const auto it = running.find(pid);
          if (it == running.end()) continue;
          ++finished;
          const bool ok = WIFEXITED(status) && (WEXITSTATUS(status) == 0 || WEXITSTATUS(status) == 3);
          if (!ok) ++failed;
          if (!globals.quiet)
            std::printf("  [%zu/%zu] %s %s\n", finished, total, it->second.c_str(),
                        ok ? (WEXITSTATUS(status) == 3 ? "done (collision)" : "done") : "FAILED (see its .log)");
          running.erase(it);
        }
        if (!args->skip_auc) {
          sim::RayCaster caster(world.mesh);
          sim::Lidar lidar;
          const Frame frame = lidar.scan(caster, world.starts.front().pose(), 0.0, 0, &runtime.threads());
          explore::AucStudyConfig auc_config;
          auc_config.seed = args->seed;
          const auto study = explore::auc_study(runtime, frame, auc_config);
          io::write_file_bytes((fs::path(args->out) / "auc_study.json").string(), explore::to_json(study).dump(2) + "\n");
          std::printf("AUC study: windowed fit %.4f s, windowless %.4f s\n", study.fit_windowed_s, study.fit_windowless_s);
          for (const auto& row : study.rows)
            std::printf("  %.1f m: AUC windowed %.4f, windowless %.4f\n", static_cast<double>(row.resolution_m),
                        row.auc_windowed, row.auc_windowless);
        }
        if (!args->skip_rd) rate_distortion_sweep(runtime, world, *args);
        const std::string script = scripts_dir() + "/report.py";
        if (fs::exists(script) && fs::exists("/usr/bin/python3")) {
          const std::string cmd = "/usr/bin/python3 '" + script + "' '" + args->out + "'";
          if ((std::fflush(stdout), std::system(cmd.c_str())) != 0) std::fprintf(stderr, "gmmx: the report script failed\n");
        } else {
          std::fprintf(stderr, "gmmx: report skipped (%s or /usr/bin/python3 not found)\n", script.c_str());
        }
        std::printf("evaluate: %zu of %zu trials succeeded; outputs in %s\n", total - failed, total, args->out.c_str());
        return failed == 0 ? 0 : 1;
      };
    }};

}  // namespace
}  // namespace gmmx::cli
