// gmmx team: starts a team of `gmmx robot` processes and a `gmmx base` station on this host, with
// scheduled faults (a robot killed, a robot joining late, the base station restarted), waits, and
// collects their outputs into one report (docs/team.md, "gmmx team").
#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "pipeline/io/input_limits.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/team/dds/bus.h"
#include "tools/gmmx/cli.h"
#include "tools/gmmx/paths.h"

namespace gmmx::cli {
namespace {

struct TeamArgs {
  std::string world = "cave";
  int robots = 2;
  std::string starts;
  double duration_s = 120.0;
  std::string out = "out/team";
  int domain = 0;
  double rate = 1.0;
  std::uint64_t seed = 1;
  bool loopback = true;
  std::vector<std::string> late, kill, start_poses;
  std::string base_restart;
  bool reference_base = false;
  double timeout_s = 0.0;
  double settle_s = 2.0;
  double linger_s = 3.0;
  double drop_rate = 0.0, duplicate_rate = 0.0;
  int reorder_window = 0;
  std::vector<std::string> robot_args;
  bool plots = true;
};

/// "A:B" -> {A, B}; throws std::invalid_argument naming the option.
std::vector<double> parse_pair(const std::string& text, const std::string& option) {
  const auto colon = text.find(':');
  if (colon == std::string::npos) throw std::invalid_argument(option + ": expected A:B, got '" + text + "'");
  return parse_numbers(text.substr(0, colon) + "," + text.substr(colon + 1), 2, option);
}

/// "K:T" -> (K, T).
std::pair<int, double> parse_event(const std::string& text, const std::string& option) {
  const std::vector<double> v = parse_pair(text, option);
  if (v[0] < 0 || v[0] != std::floor(v[0]) || v[1] < 0)
    throw std::invalid_argument(option + ": expected ROBOT:SECONDS (a robot index and a wall time >= 0), got '" + text + "'");
  return {static_cast<int>(v[0]), v[1]};
}

std::string self_exe() {
  std::error_code ec;
  const auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) throw std::runtime_error("cannot find the gmmx executable: " + ec.message());
  return p.string();
}

/// fork + exec with stdout and stderr to log_path; the child dies with the launcher (PDEATHSIG), so
/// a launcher killed on a test's failure leaves no process behind.
pid_t spawn(const std::vector<std::string>& argv, const std::string& log_path, const std::string& dds_uri) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error(std::string("fork failed: ") + std::strerror(errno));
  if (pid == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(127);
    const int fd = open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      dup2(fd, STDOUT_FILENO);
      dup2(fd, STDERR_FILENO);
      close(fd);
    }
    if (!dds_uri.empty()) setenv("CYCLONEDDS_URI", dds_uri.c_str(), 1);
    execv(argv[0].c_str(), args.data());
    _exit(127);
  }
  return pid;
}

nlohmann::json read_json(const std::filesystem::path& p) {
  std::ifstream f(p);
  if (!f) return nullptr;
  try {
    return nlohmann::json::parse(f);
  } catch (const std::exception&) {
    return nullptr;
  }
}

struct Child {
  std::string name;
  std::vector<std::string> argv;
  std::string log;
  double start_at = 0.0;
  double kill_at = -1.0;
  pid_t pid = -1;
  bool started = false, exited = false, killed = false;
  int status = 0;
};

const Command kTeam{
    "team", "run a team of robots and a base station as processes on this host (DDS), with scheduled faults",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto a = std::make_shared<TeamArgs>();
      sub.add_option("--world", a->world, "built-in world or mesh file")->capture_default_str();
      sub.add_option("--robots", a->robots, "number of robots")->check(CLI::Range(1, 64))->capture_default_str();
      sub.add_option("--starts", a->starts, "comma-separated start index per robot (default: 0, 1, ... modulo the world's)");
      sub.add_option("--duration", a->duration_s, "simulated seconds per robot")->check(positive_number())->capture_default_str();
      sub.add_option("--out", a->out, "output directory (robot_K/, base/, report.json, report.md)")->capture_default_str();
      sub.add_option("--domain", a->domain, "DDS domain id")->check(CLI::Range(0, 232))->capture_default_str();
      sub.add_option("--rate", a->rate, "simulated seconds per wall second for every robot (0: unpaced)")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--seed", a->seed, "robot K uses seed + K")->capture_default_str();
      sub.add_flag("!--no-loopback", a->loopback, "do not restrict DDS to 127.0.0.1 (CYCLONEDDS_URI as set outside)");
      sub.add_option("--start-pose", a->start_poses,
                     "ROBOT:x,y,z,yaw_deg: that robot starts there instead of at its --starts pose (repeatable; the base "
                     "station's coverage still counts the space reachable from --starts)");
      sub.add_option("--late", a->late, "ROBOT:SECONDS: start that robot this long after the others (repeatable)");
      sub.add_option("--kill", a->kill, "ROBOT:SECONDS: SIGKILL that robot at this wall time (repeatable)");
      sub.add_option("--base-restart", a->base_restart, "T1:T2: SIGKILL the base station at wall time T1, start it again at T2");
      sub.add_flag("--reference-base", a->reference_base, "also run a base station that is never restarted (base_reference/)");
      sub.add_option("--timeout", a->timeout_s, "wall seconds before everything is killed (default: duration / rate + 120)")
          ->check(non_negative_number());
      sub.add_option("--settle", a->settle_s, "wall seconds between the last robot's exit and stopping the base")
          ->check(non_negative_number())
          ->capture_default_str();
      sub.add_option("--linger", a->linger_s, "robots' --linger")->check(non_negative_number())->capture_default_str();
      sub.add_option("--drop-rate", a->drop_rate, "robots' --drop-rate")->check(CLI::Range(0.0, 0.99));
      sub.add_option("--duplicate-rate", a->duplicate_rate, "robots' --duplicate-rate")->check(CLI::Range(0.0, 0.99));
      sub.add_option("--reorder-window", a->reorder_window, "robots' --reorder-window")->check(CLI::Range(0, 1000));
      sub.add_option("--robot-arg", a->robot_args, "one more argument for every robot (repeatable, e.g. --robot-arg=--config=F)");
      sub.add_flag("!--no-plots", a->plots, "do not run tools/scripts/plot_team.py");
      return [a, &globals] {
        namespace fs = std::filesystem;
        const fs::path out(a->out);
        fs::create_directories(out);
        const std::string exe = self_exe();
        const std::string uri = a->loopback ? team::loopback_config(4 * a->robots + 8) : std::string();
        std::vector<int> starts;
        if (!a->starts.empty()) {
          for (double v : parse_numbers(a->starts, static_cast<std::size_t>(a->robots), "--starts")) {
            if (v < 0 || v != std::floor(v)) throw std::invalid_argument("--starts: start indices are integers >= 0");
            starts.push_back(static_cast<int>(v));
          }
        } else {
          for (int k = 0; k < a->robots; ++k) starts.push_back(k);
        }
        const double timeout = a->timeout_s > 0.0 ? a->timeout_s
                               : a->rate > 0.0    ? a->duration_s / a->rate + 120.0
                                                  : 3600.0;
        std::vector<std::string> global_args{exe};
        if (globals.threads > 0) global_args.push_back("--threads=" + std::to_string(globals.threads));
        if (globals.backend != "auto") global_args.push_back("--backend=" + globals.backend);

        std::vector<Child> robots(static_cast<std::size_t>(a->robots));
        for (int k = 0; k < a->robots; ++k) {
          Child& c = robots[static_cast<std::size_t>(k)];
          c.name = "robot_" + std::to_string(k);
          const fs::path dir = out / c.name;
          fs::create_directories(dir);
          c.log = (dir / "log.txt").string();
          c.argv = global_args;
          for (const std::string& s : std::vector<std::string>{"robot", "--id=" + std::to_string(k), "--world=" + a->world,
                                "--start=" + std::to_string(starts[static_cast<std::size_t>(k)]),
                                "--duration=" + io::short_number(a->duration_s), "--seed=" + std::to_string(a->seed + static_cast<std::uint64_t>(k)),
                                "--out=" + dir.string(), "--domain=" + std::to_string(a->domain),
                                "--rate=" + io::short_number(a->rate), "--linger=" + io::short_number(a->linger_s),
                                "--fault-seed=" + std::to_string(a->seed + 1000 + static_cast<std::uint64_t>(k))})
            c.argv.push_back(s);
          if (a->drop_rate > 0) c.argv.push_back("--drop-rate=" + io::short_number(a->drop_rate));
          if (a->duplicate_rate > 0) c.argv.push_back("--duplicate-rate=" + io::short_number(a->duplicate_rate));
          if (a->reorder_window > 0) c.argv.push_back("--reorder-window=" + std::to_string(a->reorder_window));
          for (const auto& extra : a->robot_args) c.argv.push_back(extra);
        }
        for (const auto& e : a->start_poses) {
          const auto colon = e.find(':');
          const std::vector<double> k = parse_numbers(e.substr(0, colon == std::string::npos ? 0 : colon), 1, "--start-pose");
          if (colon == std::string::npos || k[0] < 0 || k[0] != std::floor(k[0]) || k[0] >= a->robots)
            throw std::invalid_argument("--start-pose: expected ROBOT:x,y,z,yaw_deg with a robot index below --robots, got '" + e + "'");
          const std::string pose = e.substr(colon + 1);
          check_coordinates(parse_numbers(pose, 4, "--start-pose"), "--start-pose");
          robots[static_cast<std::size_t>(k[0])].argv.push_back("--start-pose=" + pose);
        }
        for (const auto& e : a->late) {
          const auto [k, t] = parse_event(e, "--late");
          if (k >= a->robots) throw std::invalid_argument("--late: no robot " + std::to_string(k));
          robots[static_cast<std::size_t>(k)].start_at = t;
        }
        for (const auto& e : a->kill) {
          const auto [k, t] = parse_event(e, "--kill");
          if (k >= a->robots) throw std::invalid_argument("--kill: no robot " + std::to_string(k));
          robots[static_cast<std::size_t>(k)].kill_at = t;
        }
        std::string starts_list;
        for (int s : starts) starts_list += (starts_list.empty() ? "" : ",") + std::to_string(s);
        auto base_child = [&](const std::string& name) {
          Child c;
          c.name = name;
          const fs::path dir = out / name;
          fs::create_directories(dir);
          c.log = (dir / "log.txt").string();
          c.argv = global_args;
          for (const std::string& s : std::vector<std::string>{"base", "--domain=" + std::to_string(a->domain), "--out=" + dir.string(),
                                "--world=" + a->world, "--starts=" + starts_list, "--seed=" + std::to_string(a->seed)})
            c.argv.push_back(s);
          return c;
        };
        std::vector<Child> bases{base_child("base")};
        double restart_at = -1.0;
        if (!a->base_restart.empty()) {
          const auto v = parse_pair(a->base_restart, "--base-restart");
          if (!(v[0] >= 0 && v[1] > v[0])) throw std::invalid_argument("--base-restart: expected T1:T2 with 0 <= T1 < T2");
          bases[0].kill_at = v[0];
          restart_at = v[1];
        }
        if (a->reference_base) bases.push_back(base_child("base_reference"));

        using Clock = std::chrono::steady_clock;
        const auto t0 = Clock::now();
        auto now = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
        auto poll = [&](Child& c) {
          if (!c.started || c.exited) return;
          int st = 0;
          if (waitpid(c.pid, &st, WNOHANG) == c.pid) {
            c.exited = true;
            c.status = st;
          }
        };
        auto start = [&](Child& c) {
          c.pid = spawn(c.argv, c.log, uri);
          c.started = true;
        };
        auto stop_all = [&](std::vector<Child>& cs, int sig) {
          for (Child& c : cs)
            if (c.started && !c.exited) kill(c.pid, sig);
        };
        for (Child& b : bases) start(b);
        bool restarted = restart_at < 0.0;
        double robots_done_at = -1.0;
        bool timed_out = false;
        for (;;) {
          const double t = now();
          for (Child& c : robots) {
            if (!c.started && t >= c.start_at) start(c);
            if (c.started && !c.exited && c.kill_at >= 0.0 && t >= c.kill_at) {
              kill(c.pid, SIGKILL);
              c.killed = true;
            }
            poll(c);
          }
          for (Child& b : bases) {
            if (b.started && !b.exited && b.kill_at >= 0.0 && t >= b.kill_at) {
              kill(b.pid, SIGKILL);
              b.killed = true;
              b.kill_at = -1.0;
            }
            poll(b);
          }
          if (!restarted && t >= restart_at && bases[0].exited) {
            std::fprintf(stderr, "gmmx team: base station restarted at %.1f s\n", t);
            bases[0].exited = bases[0].killed = false;
            start(bases[0]);
            restarted = true;
          }
          const bool robots_done = std::all_of(robots.begin(), robots.end(), [](const Child& c) { return c.exited; });
          if (robots_done && restarted && robots_done_at < 0.0) robots_done_at = t;
          if (robots_done_at >= 0.0 && t >= robots_done_at + a->settle_s) {
            stop_all(bases, SIGTERM);
            break;
          }
          if (t >= timeout) {
            timed_out = true;
            stop_all(robots, SIGKILL);
            stop_all(bases, SIGTERM);
            break;
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        // The base stations write their products after SIGTERM (reconstruction, coverage).
        const double base_deadline = now() + std::max(120.0, 0.5 * timeout);
        for (;;) {
          for (Child& b : bases) poll(b);
          if (std::all_of(bases.begin(), bases.end(), [](const Child& c) { return c.exited; })) break;
          if (now() >= base_deadline) {
            stop_all(bases, SIGKILL);
            for (Child& b : bases) {
              if (!b.exited) waitpid(b.pid, &b.status, 0);
              b.exited = true;
            }
            timed_out = true;
            break;
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }

        // The report.
        nlohmann::json report;
        report["world"] = a->world;
        report["robots"] = a->robots;
        report["duration_s"] = a->duration_s;
        report["rate"] = a->rate;
        report["timed_out"] = timed_out;
        auto exit_code = [](const Child& c) { return WIFEXITED(c.status) ? WEXITSTATUS(c.status) : -WTERMSIG(c.status); };
        bool ok = !timed_out;
        double min_peer = -1.0;
        int collisions = 0;
        nlohmann::json rs = nlohmann::json::array();
        for (const Child& c : robots) {
          nlohmann::json r = read_json(out / c.name / "team.json");
          const nlohmann::json s = read_json(out / c.name / "summary.json");
          if (r.is_null()) r = nlohmann::json::object();
          r["name"] = c.name;
          r["exit"] = exit_code(c);
          r["killed"] = c.killed;
          if (!s.is_null()) {
            for (const char* key : {"collisions", "min_clearance_m", "distance_travelled_m", "coverage_end", "explored_m3"})
              if (s.contains(key)) r[key] = s[key];
            collisions += s.value("collisions", 0);
          }
          if (r.contains("min_peer_distance_m") && r["min_peer_distance_m"].get<double>() >= 0.0)
            min_peer = min_peer < 0.0 ? r["min_peer_distance_m"].get<double>()
                                      : std::min(min_peer, r["min_peer_distance_m"].get<double>());
          if (!c.killed && exit_code(c) != 0) ok = false;
          rs.push_back(r);
        }
        report["robot_runs"] = rs;
        report["collisions_with_world"] = collisions;
        report["min_inter_robot_distance_m"] = min_peer;
        for (const Child& b : bases) {
          nlohmann::json s = read_json(out / b.name / "summary.json");
          if (s.is_null()) ok = false;
          report[b.name] = s;
          report[b.name + "_exit"] = exit_code(b);
          if (exit_code(b) != 0) ok = false;
        }
        report["ok"] = ok;
        io::write_file_bytes((out / "report.json").string(), report.dump(2) + "\n");
        std::ostringstream md;
        md << "# Team run: " << a->robots << " robots in " << a->world << ", " << a->duration_s << " s\n\n";
        md << "| robot | exit | keyframes published | keyframe bytes | bytes written (resends, duplicates) | merged from peers | min "
              "peer distance m | collisions |\n";
        md << "|---|---|---|---|---|---|---|---|\n";
        for (const auto& r : rs)
          md << "| " << r["name"].get<std::string>() << " | " << r["exit"] << (r["killed"].get<bool>() ? " (killed)" : "")
             << " | " << r.value("keyframes_published", 0) << " | " << r.value("keyframe_bytes", 0) << " | "
             << r.value("bytes_published", 0) << " | "
             << r.value("keyframes_merged", 0) << " | " << r.value("min_peer_distance_m", -1.0) << " | "
             << r.value("collisions", 0) << " |\n";
        const nlohmann::json& base = report["base"];
        if (!base.is_null()) {
          md << "\nBase station: " << base.value("keyframes", 0) << " keyframes";
          if (base.contains("map") && base["map"].contains("time_to_coverage_s"))
            md << ", coverage " << base["map"].value("coverage_end", 0.0) << ", time to 90 % "
               << base["map"]["time_to_coverage_s"].value("90", -1.0) << " s";
          md << "\n";
        }
        io::write_file_bytes((out / "report.md").string(), md.str());
        if (a->plots) {
          const std::string script = scripts_dir() + "/plot_team.py";
          if (fs::exists(script) && fs::exists("/usr/bin/python3")) {
            const std::string cmd = "/usr/bin/python3 '" + script + "' '" + out.string() + "' > /dev/null 2>&1";
            if ((std::fflush(stdout), std::system(cmd.c_str())) != 0 && !globals.quiet)
              std::fprintf(stderr, "gmmx team: plotting failed (python3-matplotlib?)\n");
          }
        }
        if (!globals.quiet) std::printf("%s", md.str().c_str());
        return ok ? 0 : 1;
      };
    }};

}  // namespace
}  // namespace gmmx::cli
