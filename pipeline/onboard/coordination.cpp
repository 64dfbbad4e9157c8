#include "pipeline/onboard/coordination.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace gmmx::onboard {

void CoordinationConfig::validate() const {
  auto non_negative = [](double v, const char* name) {
    if (!(std::isfinite(v) && v >= 0.0))
      throw std::invalid_argument(std::string("CoordinationConfig.") + name + " must be >= 0 and finite");
  };
  non_negative(separation_m, "separation_m");
  non_negative(spread_radius_m, "spread_radius_m");
  non_negative(spread_penalty_nats, "spread_penalty_nats");
  if (!(std::isfinite(path_step_s) && path_step_s > 0.0))
    throw std::invalid_argument("CoordinationConfig.path_step_s must be positive and finite");
}

namespace {

/// Positions along a candidate's path and along its stopping path, path_step_s apart (both ends in).
std::vector<Eigen::Vector3d> sample_paths(const planner::Candidate& c, double step_s) {
  std::vector<Eigen::Vector3d> out;
  auto sample = [&](double duration, auto&& position) {
    const int n = std::max(1, static_cast<int>(std::ceil(duration / step_s)));
    for (int k = 0; k <= n; ++k) out.push_back(position(duration * k / n));
  };
  sample(c.primitive.duration_s(), [&](double t) { return Eigen::Vector3d(c.primitive.derivative(0, t).head<3>()); });
  sample(c.stopping_path_duration_s(), [&](double t) { return c.stopping_path_position(t); });
  return out;
}

double min_distance(std::span<const Eigen::Vector3d> a, std::span<const Eigen::Vector3d> b) {
  double d = std::numeric_limits<double>::infinity();
  for (const auto& p : a)
    for (const auto& q : b) d = std::min(d, (p - q).norm());
  return d;
}

}  // namespace

CoordinationReport coordinate(planner::PlanResult& result, const planner::State& start, std::span<const PeerState> peers,
                              const CoordinationConfig& config, double stop_duration_s) {
  config.validate();
  CoordinationReport report;
  if (peers.empty()) return report;
  const int before = result.chosen;
  const std::vector<Eigen::Vector3d> here{start.position};
  int chosen = -1;
  double best = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < result.scores.size(); ++i) {
    planner::CandidateScore& s = result.scores[i];
    if (!s.feasible) continue;
    const planner::Candidate& c = result.candidates[i];
    const std::vector<Eigen::Vector3d> samples = sample_paths(c, config.path_step_s);
    const Eigen::Vector3d end = c.primitive.derivative(0, c.primitive.duration_s()).head<3>();
    bool separated = true;
    double penalty = 0.0;
    for (const PeerState& p : peers) {
      const std::vector<Eigen::Vector3d> at{p.position};
      // Already closer than the separation: do not come closer than now.
      const double need_pos = std::min(config.separation_m, (start.position - p.position).norm());
      if (min_distance(samples, at) < need_pos) separated = false;
      if (p.id < config.self_id && !p.path.empty()) {
        const double need_path = std::min(config.separation_m, min_distance(here, p.path));
        if (min_distance(samples, p.path) < need_path) separated = false;
      }
      if (config.spread_radius_m > 0.0) {
        auto near = [&](const Eigen::Vector3d& q) {
          return config.spread_penalty_nats * std::max(0.0, 1.0 - (end - q).norm() / config.spread_radius_m);
        };
        penalty += near(p.position);
        if (p.goal) penalty += near(*p.goal);
      }
    }
    if (!separated) {
      s.feasible = false;
      ++report.excluded;
      continue;
    }
    s.objective -= penalty;
    if (chosen < 0 || s.objective > best) {  // first wins ties, as in the planner
      chosen = static_cast<int>(i);
      best = s.objective;
    }
  }
  result.chosen = chosen;
  if (chosen < 0) {
    report.stopped = !result.stopped;
    result.stopped = true;
    result.trajectory = planner::MotionPrimitive::stopping(start, stop_duration_s);
  } else {
    result.stopped = false;
    result.trajectory = result.candidates[static_cast<std::size_t>(chosen)].primitive;
  }
  report.rechosen = chosen != before;
  return report;
}

}  // namespace gmmx::onboard
