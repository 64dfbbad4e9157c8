#include "pipeline/explore/run_recorder.h"

#include <cerrno>
#include <cmath>
#include <cstring>

#include <filesystem>
#include <stdexcept>

namespace gmmx {

nlohmann::json to_json(const RunSummary& s) {
  return nlohmann::json{{"mode", s.mode},
                        {"planner", s.planner},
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
                        {"link", s.link},
                        {"stage_profile", s.stage_profile}};
}

nlohmann::json RunSummary::time_to_coverage_json() const {
  nlohmann::json j = nlohmann::json::object();
  for (std::size_t i = 0; i < time_to_coverage_s.size(); ++i)
    j[std::to_string(static_cast<int>(std::lround(100.0 * kCoverageLevels[i])))] = time_to_coverage_s[i];
  return j;
}

namespace {

/// The message of a failed write: the path and errno's reason (errno is cleared before each
/// write, so 0 means the stream failed without a failing system call).
[[noreturn]] void write_failed(const std::string& path, int err) {
  throw std::runtime_error("cannot write " + path + ": " + (err != 0 ? std::strerror(err) : "I/O error"));
}

/// out_dir, created if it does not exist.
std::string created(const std::string& out_dir) {
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) throw std::runtime_error("cannot create output directory " + out_dir + ": " + ec.message());
  return out_dir;
}

std::string in_dir(const std::string& dir, const char* name) { return (std::filesystem::path(dir) / name).string(); }

}  // namespace

RunRecorder::Csv::Csv(std::string file) : path(std::move(file)) {
  errno = 0;
  out.open(path);
  check();
  out.precision(10);
}

void RunRecorder::Csv::check() const {
  if (!out) write_failed(path, errno);
}

void RunRecorder::Csv::flush() {
  check();  // a failed row keeps its own errno
  errno = 0;
  out.flush();
  check();
}

RunRecorder::RunRecorder(const std::string& out_dir)
    : dir_(created(out_dir)),
      trajectory_(in_dir(dir_, "trajectory.csv")),
      metrics_(in_dir(dir_, "metrics.csv")),
      plans_(in_dir(dir_, "plans.csv")) {
  trajectory_.out << "t,x,y,z,yaw,vx,vy,vz,clearance_m\n";
  plans_.out << "t,x,y,z,yaw,speed_mps,candidates,feasible,chosen_library,chosen_index,v_x,v_z,omega,information_nats,"
                "frontier_reward_m,objective,start_frontier_distance_m,global_frontier\n";
  metrics_.out << "t,entropy_nats,explored_m3,bytes_sent,bytes_raw,keyframes,components,frontier_cells,global_frontier_cells,"
                  "frontiers_given_up,global_frontier,coverage\n";
  trajectory_.flush();
  plans_.flush();
  metrics_.flush();
}

// Each row clears errno first, so a failing write(2) inside the row leaves its reason for check().
void RunRecorder::trajectory(const TrajectorySample& s) {
  errno = 0;
  trajectory_.out << s.t << ',' << s.x << ',' << s.y << ',' << s.z << ',' << s.yaw << ',' << s.vx << ',' << s.vy << ','
                  << s.vz << ',' << s.clearance_m << '\n';
  trajectory_.check();
}

void RunRecorder::metrics(const MetricsSample& s) {
  errno = 0;
  metrics_.out << s.t << ',' << s.entropy_nats << ',' << s.explored_m3 << ',' << s.bytes_sent << ',' << s.bytes_raw << ','
               << s.keyframes << ',' << s.components << ',' << s.frontier_cells << ',' << s.global_frontier_cells << ','
               << s.frontiers_given_up << ',' << s.global_frontier << ',' << s.coverage << '\n';
  metrics_.flush();
  trajectory_.flush();
  plans_.flush();
}

void RunRecorder::plan(const PlanSample& s) {
  errno = 0;
  plans_.out << s.t << ',' << s.x << ',' << s.y << ',' << s.z << ',' << s.yaw << ',' << s.speed_mps << ',' << s.candidates
             << ',' << s.feasible << ',' << s.chosen_library << ',' << s.chosen_index << ',' << s.v_x << ',' << s.v_z << ','
             << s.omega << ',' << s.information_nats << ',' << s.frontier_reward_m << ',' << s.objective << ','
             << s.start_frontier_distance_m << ',' << s.global_frontier << '\n';
  plans_.check();
}

void RunRecorder::summary(const RunSummary& s) {
  trajectory_.flush();
  metrics_.flush();
  plans_.flush();
  write_file("summary.json", to_json(s).dump(2) + "\n");
}

void RunRecorder::write_file(const std::string& name, const std::string& content) const {
  const std::string path = in_dir(dir_, name.c_str());
  errno = 0;
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) write_failed(path, errno);
  f.write(content.data(), static_cast<std::streamsize>(content.size()));
  f.close();  // the buffered bytes reach the file here: a full disk shows up on close
  if (!f) write_failed(path, errno);
}

}  // namespace gmmx
