#pragma once
// The simulated vehicle. As in the paper (Section VI-A: "ground truth poses"), it follows its
// time-parameterised trajectory exactly: there is no dynamics or state estimation error, so the
// sensor pose of every scan is the trajectory's pose at the scan time. What the simulator adds is
// the safety record: the minimum clearance (distance from the vehicle's centre to the world mesh,
// by an Embree closest-point query) along the whole run, sampled at least every
// `max_check_step_m` of travel between calls, and a collision flag when the clearance falls
// below the collision radius.

#include <functional>
#include <limits>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "pipeline/sim/ray_caster.h"
#include "pipeline/types.h"

namespace gmmx::sim {

struct VehicleState {
  double t_s = 0.0;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  ///< body origin, world frame
  double yaw_rad = 0.0;                                  ///< heading about world z
  Eigen::Vector3d velocity_mps = Eigen::Vector3d::Zero();
  double yaw_rate_radps = 0.0;
  /// T_W_B: body to world (x forward, z up; the body does not roll or pitch, like a multirotor
  /// following the paper's forward-arc motion primitives).
  Pose pose() const;
};

/// A time-parameterised trajectory: the vehicle's state at any t in [start_time(), end_time()].
class Trajectory {
 public:
  virtual ~Trajectory() = default;
  virtual VehicleState at(double t_s) const = 0;
  virtual double start_time() const { return 0.0; }
  virtual double end_time() const { return std::numeric_limits<double>::infinity(); }
};

/// A trajectory from a callback (e.g. the planner's chosen motion primitive, re-planned online).
class FunctionTrajectory final : public Trajectory {
 public:
  explicit FunctionTrajectory(std::function<VehicleState(double)> f, double t0 = 0.0,
                              double t1 = std::numeric_limits<double>::infinity());
  VehicleState at(double t_s) const override;
  double start_time() const override { return t0_; }
  double end_time() const override { return t1_; }

 private:
  std::function<VehicleState(double)> f_;
  double t0_, t1_;
};

/// Piecewise-linear motion through timed waypoints (position and yaw interpolated linearly, yaw
/// along the shorter way round); constant velocity on each segment; holds the end points outside
/// the time range. Throws std::invalid_argument unless times strictly increase and all is finite.
class WaypointTrajectory final : public Trajectory {
 public:
  struct Waypoint {
    double t_s;
    Eigen::Vector3d position_m;
    double yaw_rad;
  };
  explicit WaypointTrajectory(std::vector<Waypoint> waypoints);
  VehicleState at(double t_s) const override;
  double start_time() const override { return wp_.front().t_s; }
  double end_time() const override { return wp_.back().t_s; }

 private:
  std::vector<Waypoint> wp_;
};

struct VehicleConfig {
  double collision_radius_m = 0.5;  ///< a ~0.6 m multirotor (the paper's platform) plus margin
  double max_check_step_m = 0.1;    ///< clearance sampled at least every 10 cm of travel (< radius / 4)
  double clearance_query_radius_m = 20.0;  ///< clearances beyond this are reported as this (speed)
  Pose T_B_S = Pose::Identity();    ///< sensor mount: sensor to body
};

class Vehicle {
 public:
  /// `caster` must outlive the vehicle. Starts at trajectory->start_time().
  Vehicle(const RayCaster& caster, std::shared_ptr<const Trajectory> trajectory, VehicleConfig config = {});

  /// Moves to time t_s (>= the current time), checking the clearance along the way. Returns the
  /// new state. Throws std::invalid_argument for t_s earlier than now or not finite.
  const VehicleState& advance_to(double t_s);

  const VehicleState& state() const { return state_; }
  /// The sensor pose now: T_W_S = T_W_B * T_B_S.
  Pose sensor_pose() const { return state_.pose() * config_.T_B_S; }
  /// Replaces the trajectory from now on (online re-planning); the state jumps to the new
  /// trajectory's state at the current time.
  void set_trajectory(std::shared_ptr<const Trajectory> trajectory);

  double clearance_now_m() const { return clearance_now_; }
  double min_clearance_m() const { return min_clearance_; }
  double min_clearance_time_s() const { return min_clearance_t_; }
  bool collided() const { return collisions_ > 0; }
  /// Clearance samples below the collision radius, and the time of the first one (NaN if none).
  std::size_t collision_samples() const { return collisions_; }
  double first_collision_time_s() const { return first_collision_t_; }
  /// Distance travelled so far, m.
  double distance_m() const { return distance_; }

 private:
  double clearance(const Eigen::Vector3d& p) const;
  void record(double t, double c);
  const RayCaster& caster_;
  std::shared_ptr<const Trajectory> traj_;
  VehicleConfig config_;
  VehicleState state_;
  double clearance_now_ = 0.0;
  double min_clearance_ = std::numeric_limits<double>::infinity();
  double min_clearance_t_ = 0.0;
  std::size_t collisions_ = 0;
  double first_collision_t_ = std::numeric_limits<double>::quiet_NaN();
  double distance_ = 0.0;
};

}  // namespace gmmx::sim
