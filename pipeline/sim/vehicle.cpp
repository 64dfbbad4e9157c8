#include "pipeline/sim/vehicle.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gmmx::sim {

Pose VehicleState::pose() const {
  Pose T = Pose::Identity();
  T.translation() = position_m;
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T;
}

FunctionTrajectory::FunctionTrajectory(std::function<VehicleState(double)> f, double t0, double t1)
    : f_(std::move(f)), t0_(t0), t1_(t1) {
  if (!f_) throw std::invalid_argument("FunctionTrajectory: empty callback");
  if (!std::isfinite(t0) || !(t1 >= t0)) throw std::invalid_argument("FunctionTrajectory: need finite t0 <= t1");
}

VehicleState FunctionTrajectory::at(double t_s) const {
  VehicleState s = f_(t_s);
  s.t_s = t_s;
  return s;
}

WaypointTrajectory::WaypointTrajectory(std::vector<Waypoint> waypoints) : wp_(std::move(waypoints)) {
  if (wp_.empty()) throw std::invalid_argument("WaypointTrajectory: no waypoints");
  for (std::size_t i = 0; i < wp_.size(); ++i) {
    if (!std::isfinite(wp_[i].t_s) || !wp_[i].position_m.allFinite() || !std::isfinite(wp_[i].yaw_rad))
      throw std::invalid_argument("WaypointTrajectory: waypoint " + std::to_string(i) + " is not finite");
    if (i > 0 && !(wp_[i].t_s > wp_[i - 1].t_s))
      throw std::invalid_argument("WaypointTrajectory: times must strictly increase (waypoint " + std::to_string(i) + ")");
  }
}

VehicleState WaypointTrajectory::at(double t) const {
  VehicleState s;
  s.t_s = t;
  if (t <= wp_.front().t_s || wp_.size() == 1) {
    s.position_m = wp_.front().position_m;
    s.yaw_rad = wp_.front().yaw_rad;
    return s;
  }
  if (t >= wp_.back().t_s) {
    s.position_m = wp_.back().position_m;
    s.yaw_rad = wp_.back().yaw_rad;
    return s;
  }
  const auto it = std::upper_bound(wp_.begin(), wp_.end(), t, [](double v, const Waypoint& w) { return v < w.t_s; });
  const Waypoint& b = *it;
  const Waypoint& a = *(it - 1);
  const double dt = b.t_s - a.t_s, u = (t - a.t_s) / dt;
  const double dyaw = std::remainder(b.yaw_rad - a.yaw_rad, 2.0 * M_PI);  // the shorter way round
  s.position_m = a.position_m + u * (b.position_m - a.position_m);
  s.yaw_rad = std::remainder(a.yaw_rad + u * dyaw, 2.0 * M_PI);
  s.velocity_mps = (b.position_m - a.position_m) / dt;
  s.yaw_rate_radps = dyaw / dt;
  return s;
}

Vehicle::Vehicle(const RayCaster& caster, std::shared_ptr<const Trajectory> trajectory, VehicleConfig config)
    : caster_(caster), traj_(std::move(trajectory)), config_(config) {
  if (!traj_) throw std::invalid_argument("Vehicle: no trajectory");
  if (!(config_.collision_radius_m >= 0.0) || !(config_.max_check_step_m > 0.0) ||
      !(config_.clearance_query_radius_m > config_.collision_radius_m))
    throw std::invalid_argument(
        "VehicleConfig: need collision_radius_m >= 0, max_check_step_m > 0, clearance_query_radius_m > collision_radius_m");
  state_ = traj_->at(traj_->start_time());
  if (!state_.position_m.allFinite()) throw std::invalid_argument("Vehicle: trajectory gives a non-finite start");
  clearance_now_ = clearance(state_.position_m);
  record(state_.t_s, clearance_now_);
}

double Vehicle::clearance(const Eigen::Vector3d& p) const {
  const float c = caster_.closest_distance(p.cast<float>(), static_cast<float>(config_.clearance_query_radius_m));
  return c == RayCaster::kNoHit ? config_.clearance_query_radius_m : static_cast<double>(c);
}

void Vehicle::record(double t, double c) {
  if (c < min_clearance_) {
    min_clearance_ = c;
    min_clearance_t_ = t;
  }
  if (c < config_.collision_radius_m) {
    if (collisions_ == 0) first_collision_t_ = t;
    ++collisions_;
  }
}

void Vehicle::set_trajectory(std::shared_ptr<const Trajectory> trajectory) {
  if (!trajectory) throw std::invalid_argument("Vehicle::set_trajectory: null");
  traj_ = std::move(trajectory);
  const double t = state_.t_s;
  state_ = traj_->at(t);
  state_.t_s = t;
  clearance_now_ = clearance(state_.position_m);
  record(t, clearance_now_);
}

const VehicleState& Vehicle::advance_to(double t1) {
  const double t0 = state_.t_s;
  if (!std::isfinite(t1) || t1 < t0)
    throw std::invalid_argument("Vehicle::advance_to: time " + std::to_string(t1) + " is before now (" +
                                std::to_string(t0) + ") or not finite");
  if (t1 == t0) return state_;
  const VehicleState end = traj_->at(t1);
  if (!end.position_m.allFinite()) throw std::invalid_argument("Vehicle: trajectory gives a non-finite position");
  // Enough samples that consecutive ones are at most max_check_step apart: by the chord and by the
  // speeds at both ends (a curved path is longer than its chord); capped for very long jumps.
  const double chord = (end.position_m - state_.position_m).norm();
  const double by_speed = std::max(state_.velocity_mps.norm(), end.velocity_mps.norm()) * (t1 - t0);
  const double n_d = std::ceil(std::max(chord, by_speed) / config_.max_check_step_m);
  const std::size_t n = static_cast<std::size_t>(std::clamp(n_d, 1.0, 1e6));
  Eigen::Vector3d prev = state_.position_m;
  for (std::size_t k = 1; k <= n; ++k) {
    const double t = k == n ? t1 : t0 + (t1 - t0) * static_cast<double>(k) / static_cast<double>(n);
    const VehicleState s = k == n ? end : traj_->at(t);
    const double c = clearance(s.position_m);
    record(t, c);
    distance_ += (s.position_m - prev).norm();
    prev = s.position_m;
    if (k == n) clearance_now_ = c;
  }
  state_ = end;
  state_.t_s = t1;
  return state_;
}

}  // namespace gmmx::sim
