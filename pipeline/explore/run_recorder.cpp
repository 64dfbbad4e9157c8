#include "pipeline/explore/run_recorder.h"

#include <cmath>

#include <filesystem>
#include <stdexcept>

namespace gmmx {

nlohmann::json to_json(const RunSummary& s) {
  return nlohmann::json{{"mode", s.mode},
                        {"world", s.world},
                        {"seed", s.seed},
                        {"start", s.start},
                        {"start_name", s.start_name},
                        {"duration_s", s.duration_s},
                        {"bytes_sent", s.bytes_sent},
                        {"bytes_raw", s.bytes_raw},
                        {"entropy_start_nats", s.entropy_start_nats},
                        {"entropy_end_nats", s.entropy_end_nats},
                        {"explored_m3", s.explored_m3},
                        {"collisions", s.collisions},
                        {"min_clearance_m", s.min_clearance_m},
                        {"distance_travelled_m", s.distance_travelled_m},
                        {"keyframes", s.keyframes},
                        {"plans", s.plans},
                        {"plans_stopped", s.plans_stopped},
                        {"plans_global_frontier", s.plans_global_frontier},
                        {"plans_late", s.plans_late},
                        {"frames", s.frames},
                        {"frames_dropped", s.frames_dropped},
                        {"stopped_early", s.stopped_early},
                        {"complete_t_s", s.complete_t_s},
                        {"reachable_m3", s.reachable_m3},
                        {"coverage_end", s.coverage_end},
                        {"time_to_coverage_s", s.time_to_coverage_json()},
                        {"after_complete", s.after_complete},
                        {"returned_home", s.returned_home},
                        {"wall_s", s.wall_s},
                        {"backend", s.backend},
                        {"stage_profile", s.stage_profile}};
}

nlohmann::json RunSummary::time_to_coverage_json() const {
  nlohmann::json j = nlohmann::json::object();
  for (std::size_t i = 0; i < time_to_coverage_s.size(); ++i)
    j[std::to_string(static_cast<int>(std::lround(100.0 * kCoverageLevels[i])))] = time_to_coverage_s[i];
  return j;
}

namespace {
std::ofstream open_or_throw(const std::filesystem::path& p) {
  std::ofstream f(p);
  if (!f) throw std::runtime_error("cannot write " + p.string());
  f.precision(10);
  return f;
}
}  // namespace

RunRecorder::RunRecorder(const std::string& out_dir) : dir_(out_dir) {
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) throw std::runtime_error("cannot create output directory " + out_dir + ": " + ec.message());
  trajectory_ = open_or_throw(std::filesystem::path(out_dir) / "trajectory.csv");
  metrics_ = open_or_throw(std::filesystem::path(out_dir) / "metrics.csv");
  plans_ = open_or_throw(std::filesystem::path(out_dir) / "plans.csv");
  trajectory_ << "t,x,y,z,yaw,vx,vy,vz,clearance_m\n";
  plans_ << "t,x,y,z,yaw,speed_mps,candidates,feasible,chosen_library,chosen_index,v_x,v_z,omega,information_nats,"
            "frontier_reward_m,objective,start_frontier_distance_m,global_frontier\n";
  metrics_ << "t,entropy_nats,explored_m3,bytes_sent,bytes_raw,keyframes,components,frontier_cells,global_frontier_cells,"
              "frontiers_given_up,global_frontier,coverage\n";
}

void RunRecorder::trajectory(const TrajectorySample& s) {
  trajectory_ << s.t << ',' << s.x << ',' << s.y << ',' << s.z << ',' << s.yaw << ',' << s.vx << ',' << s.vy << ','
              << s.vz << ',' << s.clearance_m << '\n';
}

void RunRecorder::metrics(const MetricsSample& s) {
  metrics_ << s.t << ',' << s.entropy_nats << ',' << s.explored_m3 << ',' << s.bytes_sent << ',' << s.bytes_raw << ','
           << s.keyframes << ',' << s.components << ',' << s.frontier_cells << ',' << s.global_frontier_cells << ','
           << s.frontiers_given_up << ',' << s.global_frontier << ',' << s.coverage << '\n';
  metrics_.flush();
  trajectory_.flush();
  plans_.flush();
}

void RunRecorder::plan(const PlanSample& s) {
  plans_ << s.t << ',' << s.x << ',' << s.y << ',' << s.z << ',' << s.yaw << ',' << s.speed_mps << ',' << s.candidates
         << ',' << s.feasible << ',' << s.chosen_library << ',' << s.chosen_index << ',' << s.v_x << ',' << s.v_z << ','
         << s.omega << ',' << s.information_nats << ',' << s.frontier_reward_m << ',' << s.objective << ','
         << s.start_frontier_distance_m << ',' << s.global_frontier << '\n';
}

void RunRecorder::summary(const RunSummary& s) {
  trajectory_.flush();
  metrics_.flush();
  plans_.flush();
  auto f = open_or_throw(std::filesystem::path(dir_) / "summary.json");
  f << to_json(s).dump(2) << '\n';
  if (!f) throw std::runtime_error("cannot write " + dir_ + "/summary.json");
}

}  // namespace gmmx
