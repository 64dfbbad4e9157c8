// The vehicle: exact trajectory following, clearance against analytic distances in the box room
// (walls and the pillar), collision detection, and the simulated source built on it.
#include <cmath>
#include <memory>

#include <gtest/gtest.h>

#include "pipeline/sim/sim_source.h"
#include "pipeline/sim/vehicle.h"
#include "pipeline/sim/world.h"

namespace gmmx::sim {
namespace {

// Embree point queries in float32 over a 12 m room: distances to ~1e-6 m; 1e-4 is generous.
constexpr double kDistTol = 1e-4;

std::shared_ptr<const Trajectory> line(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double T) {
  return std::make_shared<WaypointTrajectory>(
      std::vector<WaypointTrajectory::Waypoint>{{0.0, a, 0.0}, {T, b, 0.0}});
}

TEST(Vehicle, FollowsTheTrajectoryExactly) {
  const World room = load_world("box-room");
  const RayCaster rc(room.mesh);
  auto traj = std::make_shared<WaypointTrajectory>(std::vector<WaypointTrajectory::Waypoint>{
      {0.0, {2, 2, 1.5}, 0.0}, {4.0, {2, 6, 1.5}, M_PI / 2}, {6.0, {4, 6, 1.0}, -3.0}});
  VehicleConfig cfg;
  cfg.T_B_S.translation() << 0.1, 0.0, 0.2;
  Vehicle v(rc, traj, cfg);
  EXPECT_EQ(v.state().position_m, Eigen::Vector3d(2, 2, 1.5));
  v.advance_to(1.0);
  EXPECT_TRUE(v.state().position_m.isApprox(Eigen::Vector3d(2, 3, 1.5)));
  EXPECT_TRUE(v.state().velocity_mps.isApprox(Eigen::Vector3d(0, 1, 0)));
  EXPECT_NEAR(v.state().yaw_rad, M_PI / 8, 1e-12);
  // The sensor pose is the body pose times the mount.
  EXPECT_TRUE(v.sensor_pose().translation().isApprox(Eigen::Vector3d(2, 3, 1.5) +
                                                    Eigen::AngleAxisd(M_PI / 8, Eigen::Vector3d::UnitZ()) *
                                                        Eigen::Vector3d(0.1, 0, 0.2)));
  v.advance_to(5.0);
  // Yaw from pi/2 to -3 goes the short way (through pi): halfway is pi/2 + (2pi - 3 - pi/2)/2... i.e.
  // remainder(-3 - pi/2, 2 pi) = 2pi - 3 - pi/2 ~ 1.712, half of it past pi/2.
  EXPECT_NEAR(v.state().yaw_rad, M_PI / 2 + 0.5 * std::remainder(-3.0 - M_PI / 2, 2 * M_PI), 1e-12);
  v.advance_to(100.0);  // holds the last waypoint
  EXPECT_EQ(v.state().position_m, Eigen::Vector3d(4, 6, 1.0));
  // Distance sums the chords between clearance samples (<= 0.1 m apart), which cut the waypoint
  // corner by less than one sample spacing.
  EXPECT_NEAR(v.distance_m(), 4.0 + std::sqrt(4.0 + 0.25), 0.1);
  EXPECT_LE(v.distance_m(), 4.0 + std::sqrt(4.0 + 0.25) + 1e-9);
  EXPECT_THROW(v.advance_to(50.0), std::invalid_argument);
  EXPECT_THROW(v.advance_to(std::nan("")), std::invalid_argument);
}

TEST(Vehicle, ClearancePastThePillarMatchesAnalyticDistance) {
  const World room = load_world("box-room");  // pillar [5.5, 6.5] x [3.5, 4.5] x [0, 3]
  const RayCaster rc(room.mesh);
  Vehicle v(rc, line({2, 5.2, 1.5}, {10, 5.2, 1.5}, 8.0));
  for (double t = 0.1; t <= 8.0 + 1e-9; t += 0.1) v.advance_to(std::min(t, 8.0));
  EXPECT_NEAR(v.min_clearance_m(), 0.7, kDistTol);  // to the pillar face y = 4.5
  const double x_at_min = 2.0 + v.min_clearance_time_s();
  EXPECT_GE(x_at_min, 5.5 - 1e-9);
  EXPECT_LE(x_at_min, 6.5 + 1e-9);
  EXPECT_FALSE(v.collided());
  EXPECT_TRUE(std::isnan(v.first_collision_time_s()));
  // At the end: 2 m from the east wall, 1.5 m from floor and ceiling.
  EXPECT_NEAR(v.clearance_now_m(), 1.5, kDistTol);
}

TEST(Vehicle, CircleAroundThePillarCornerDistance) {
  const World room = load_world("box-room");
  const RayCaster rc(room.mesh);
  // A 2 m circle about the pillar's axis: nearest to the pillar at the corners, 2 - sqrt(0.5) m.
  auto circle = std::make_shared<FunctionTrajectory>(
      [](double t) {
        VehicleState s;
        const double th = 0.5 * t;
        s.position_m = Eigen::Vector3d(6 + 2 * std::cos(th), 4 + 2 * std::sin(th), 1.5);
        s.velocity_mps = Eigen::Vector3d(-std::sin(th), std::cos(th), 0.0);
        s.yaw_rad = th + M_PI / 2;
        return s;
      },
      0.0, 4 * M_PI);
  Vehicle v(rc, circle);
  v.advance_to(4 * M_PI);  // one jump: the vehicle samples every 10 cm of the 12.6 m path itself
  // Sampling every 0.1 m of arc near a corner minimum: d(s) = d_min + s^2 / (2 * 2 m) roughly,
  // so the nearest sample is at most 0.05^2 / 4 = 6e-4 m above the true minimum.
  EXPECT_NEAR(v.min_clearance_m(), 2.0 - std::sqrt(0.5), 7e-4);
  EXPECT_GE(v.min_clearance_m(), 2.0 - std::sqrt(0.5) - kDistTol);
  EXPECT_NEAR(v.distance_m(), 4 * M_PI, 0.01);
  EXPECT_FALSE(v.collided());
}

TEST(Vehicle, FlagsCollisionsBetweenScans) {
  const World room = load_world("box-room");
  const RayCaster rc(room.mesh);
  // Towards the east wall (x = 12), ending 0.2 m from it; checked only at t = 0 and t = 9.8 by the
  // caller, the vehicle samples the path in between.
  VehicleConfig cfg;
  cfg.collision_radius_m = 0.5;
  Vehicle v(rc, line({2, 2, 1.5}, {11.8, 2, 1.5}, 9.8), cfg);
  v.advance_to(9.8);
  EXPECT_TRUE(v.collided());
  EXPECT_NEAR(v.min_clearance_m(), 0.2, kDistTol);
  // Clearance < 0.5 m once x > 11.5 m, i.e. t > 9.5 s; samples every 0.1 m of travel (0.1 s).
  EXPECT_GE(v.first_collision_time_s(), 9.5 - 1e-9);
  EXPECT_LE(v.first_collision_time_s(), 9.6 + 1e-9);
  EXPECT_GE(v.collision_samples(), 3u);
  EXPECT_THROW(Vehicle(rc, nullptr), std::invalid_argument);
  cfg.max_check_step_m = 0.0;
  EXPECT_THROW(Vehicle(rc, line({2, 2, 1.5}, {3, 2, 1.5}, 1.0), cfg), std::invalid_argument);
}

TEST(SimSource, YieldsFramesAtTheLidarRateFromGroundTruthPoses) {
  const World room = load_world("box-room");
  SimSourceConfig cfg;
  cfg.duration_s = 100.0;
  auto traj = line({2, 2, 1.5}, {4, 2, 1.5}, 1.0);
  SimSource src(room, traj, cfg);
  ASSERT_TRUE(src.size().has_value());
  EXPECT_EQ(*src.size(), 11u);
  std::size_t n = 0;
  while (auto f = src.next()) {
    EXPECT_EQ(f->sequence, n);
    EXPECT_NEAR(f->t, 0.1 * double(n), 1e-12);
    EXPECT_TRUE(f->T_W_S.translation().isApprox(Eigen::Vector3d(2 + 2 * f->t, 2, 1.5), 1e-12));
    EXPECT_EQ(f->points.cols(), 28800);  // closed room
    ++n;
  }
  EXPECT_EQ(n, 11u);
  EXPECT_FALSE(src.vehicle().collided());
  EXPECT_NEAR(src.vehicle().min_clearance_m(), 1.5, kDistTol);
}

}  // namespace
}  // namespace gmmx::sim
