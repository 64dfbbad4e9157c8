#pragma once
// The files of one exploration run, an interface scripts rely on (tools/scripts/plot_run.py,
// report.py): names and leading columns are fixed.
//
//   trajectory.csv  t, x, y, z, yaw (world frame), then vx, vy, vz, clearance_m; every sensor tick (10 Hz)
//   metrics.csv     t, entropy_nats, explored_m3, bytes_sent, then bytes_raw, keyframes, components,
//                   the frontier counts and the coverage of the reachable volume; 1 Hz
//   plans.csv       one row per planning round: start state, feasible candidates, the chosen action
//                   and its I, V and objective, d(x) at the start (for debugging the planner)
//   summary.json    mode, duration_s, bytes_sent, entropy_start_nats, entropy_end_nats, collisions,
//                   min_clearance_m, and more (see RunSummary)

#include <array>
#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace gmmx {

struct TrajectorySample {
  double t = 0.0;
  double x = 0.0, y = 0.0, z = 0.0, yaw = 0.0;
  double vx = 0.0, vy = 0.0, vz = 0.0;
  double clearance_m = 0.0;
};

struct MetricsSample {
  double t = 0.0;
  double entropy_nats = 0.0;
  double explored_m3 = 0.0;
  std::uint64_t bytes_sent = 0;
  std::uint64_t bytes_raw = 0;
  std::uint64_t keyframes = 0;
  std::uint64_t components = 0;
  // The last planning round: local-grid frontier cells, the global memory's live and given-up
  // frontier cells, and whether d(x) came from the memory (planner::PlanResult).
  std::uint64_t frontier_cells = 0;
  std::uint64_t global_frontier_cells = 0;
  std::uint64_t frontiers_given_up = 0;
  int global_frontier = 0;
  /// Known share of the reachable free space (ground truth, pipeline/sim/reachable.h); -1: not measured.
  double coverage = -1.0;
};

/// One planning round (planner::PlanResult, condensed). chosen_* are -1 / 0 when the planner stopped.
struct PlanSample {
  double t = 0.0;
  double x = 0.0, y = 0.0, z = 0.0, yaw = 0.0, speed_mps = 0.0;  ///< the state planned from
  int candidates = 0;
  int feasible = 0;
  int chosen_library = -1;
  int chosen_index = -1;
  double v_x = 0.0, v_z = 0.0, omega = 0.0;  ///< the chosen action
  double information_nats = 0.0;
  double frontier_reward_m = 0.0;
  double objective = 0.0;
  double start_frontier_distance_m = 0.0;  ///< inf when no frontier is reachable
  int global_frontier = 0;                 ///< d(x) came from the global frontier memory
};

struct RunSummary {
  std::string mode;
  std::string planner;          ///< the planner's objective: csqmi or nearest-frontier
  std::string world;
  std::uint64_t seed = 0;
  int start = -1;               ///< index of the world's start pose (-1: a custom pose)
  std::string start_name;
  double duration_s = 0.0;
  std::uint64_t bytes_sent = 0;
  std::uint64_t bytes_raw = 0;
  double entropy_start_nats = 0.0;
  double entropy_end_nats = 0.0;
  double explored_m3 = 0.0;
  int collisions = 0;
  double min_clearance_m = 0.0;
  double distance_travelled_m = 0.0;
  std::uint64_t keyframes = 0;
  std::uint64_t plans = 0;
  std::uint64_t plans_stopped = 0;          ///< planning rounds with no feasible action
  std::uint64_t plans_global_frontier = 0;  ///< rounds whose d(x) came from the global frontier memory
  std::uint64_t plans_late = 0;       ///< real-time mode: plans discarded because they finished too late
  std::uint64_t frames = 0;           ///< sensor frames mapped
  std::uint64_t frames_dropped = 0;   ///< real-time mode: frames dropped because mapping overran
  bool stopped_early = false;         ///< the run ended before duration_s because the vehicle was stuck
  double complete_t_s = -1.0;         ///< when the onboard module reported the exploration complete; -1: never
  double reachable_m3 = 0.0;          ///< ground truth: the free space reachable from the start inside the bounds (0: not measured)
  double coverage_end = -1.0;         ///< known share of it at the end (-1: not measured)
  /// First time the coverage reached each share of kCoverageLevels (-1: not reached).
  static constexpr double kCoverageLevels[] = {0.5, 0.8, 0.9, 0.95, 0.99};
  std::array<double, 5> time_to_coverage_s{-1.0, -1.0, -1.0, -1.0, -1.0};
  nlohmann::json time_to_coverage_json() const;  ///< {"50": t, "80": t, ...}
  std::string after_complete;         ///< what the run did then: stop, return or continue
  bool returned_home = false;         ///< after_complete = return: the vehicle reached its start again
  double wall_s = 0.0;
  std::string backend;
  nlohmann::json stage_profile = nlohmann::json::array();  ///< [{name, calls, mean_s, p95_s, total_s}]
  /// The link: keyframe format, rate, bytes sent and delivered, keyframe latency (explorer.cpp).
  nlohmann::json link = nlohmann::json::object();
};

nlohmann::json to_json(const RunSummary& s);

/// Streams the CSVs as the run goes (flushed every metrics row) and writes summary.json at the end.
/// Every write is checked: a file that cannot be created or written (a full disk, an I/O error)
/// throws std::runtime_error "cannot write <path>: <reason from errno>", so a run never ends as a
/// success with a truncated file.
class RunRecorder {
 public:
  explicit RunRecorder(const std::string& out_dir);
  void trajectory(const TrajectorySample& s);
  void metrics(const MetricsSample& s);
  void plan(const PlanSample& s);
  /// Flushes the CSVs (checked) and writes summary.json.
  void summary(const RunSummary& s);
  /// Writes `content` as <out_dir>/<name> (the ledger, the profile table) with the same checks.
  void write_file(const std::string& name, const std::string& content) const;
  const std::string& dir() const { return dir_; }

 private:
  /// A CSV of the run: its stream and the path its errors name.
  struct Csv {
    std::string path;
    std::ofstream out;
    explicit Csv(std::string file);
    /// Throws if a write since the stream was last good failed.
    void check() const;
    void flush();
  };
  std::string dir_;
  Csv trajectory_;
  Csv metrics_;
  Csv plans_;
};

}  // namespace gmmx
