#pragma once
// The gmmx ROS node's mapping, apart from ROS (docs/ros.md): the onboard module (planner off) fed
// PointCloud2 messages at their sensor poses, and what the node publishes from it: each keyframe's
// link message, the occupied GMM components as ellipsoids, the local grid's occupied cells and,
// with the planner on, the chosen motion primitive sampled as a path.
// This header is ROS-free C++17 like pipeline/ros/bag_reader.h: gmmx_node.cpp (roscpp, C++17)
// includes it, node_core.cpp (C++20) implements it.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/io/pointcloud2.h"
#include "pipeline/ros/bag_reader.h"

namespace gmmx::node {

/// The node's parameters, named like octomap_server's where one exists (docs/ros.md lists them).
struct NodeParams {
  double r_max_m = 5.0;            ///< sensor_model/max_range: the mapping range (Sec. IV-A)
  int windows = 10;                ///< W
  int components = 10;             ///< M
  double resolution_m = 0.2;       ///< local grid cell
  double keyframe_half_extent_m[3] = {2.0, 2.0, 1.0};
  std::uint64_t seed = 1;
  std::string backend = "auto";    ///< auto, cpu or opencl
  int threads = 0;                 ///< 0: the default budget
  /// The onboard planner (Algorithm 1) from each cloud's pose, at most once per plan_period_s of
  /// cloud stamps; it needs the exploration bounds (the geofence, world frame).
  bool planner = false;
  double plan_period_s = 1.0;      ///< the paper plans at 1 Hz
  double path_step_s = 0.1;        ///< spacing of the published path's poses along the primitive
  double bounds_min[3] = {0.0, 0.0, 0.0};
  double bounds_max[3] = {0.0, 0.0, 0.0};
};

/// One link message: a keyframe as the robot transmits it.
struct KeyframeMessage {
  std::uint64_t id = 0;
  double t = 0.0;
  std::vector<std::uint8_t> bytes;
};

/// An occupied component for rviz: centre, orientation (w, x, y, z) of the covariance's eigenvectors,
/// and the full axis lengths (2 standard deviations along each).
struct Ellipsoid {
  std::uint64_t keyframe = 0;
  double center[3] = {0.0, 0.0, 0.0};
  double q[4] = {1.0, 0.0, 0.0, 0.0};
  double scale[3] = {0.0, 0.0, 0.0};
  double weight = 0.0;
};

/// One pose of a published path: time from the plan's start, position, yaw (rad, about z).
struct PathPose {
  double t = 0.0;
  double position[3] = {0.0, 0.0, 0.0};
  double yaw = 0.0;
};

/// The trajectory of one planning round, sampled every path_step_s over the primitive's duration.
struct PlannedPath {
  double stamp_s = 0.0;   ///< the cloud stamp the round planned at (pose times are relative to it)
  bool stopped = false;   ///< no feasible candidate: the stopping primitive
  std::vector<PathPose> poses;
};

class NodeCore {
 public:
  /// Throws std::invalid_argument naming a bad parameter.
  explicit NodeCore(const NodeParams& params);
  ~NodeCore();
  NodeCore(const NodeCore&) = delete;
  NodeCore& operator=(const NodeCore&) = delete;

  /// Maps one cloud taken at T_W_S; returns the keyframe messages it produced (zero or one).
  /// Throws io::FormatError for a malformed cloud (the node logs it and goes on).
  std::vector<KeyframeMessage> insert(const io::PointCloud2& cloud, const ros::RigidTransform& T_W_S);
  /// With the planner on: a planning round from the vehicle at rest at T_W_S (tf gives no velocity)
  /// when plan_period_s has passed since the last round (in cloud stamps), after the cloud at
  /// stamp_s was inserted; nullopt when the planner is off, no cloud was mapped yet or a round is
  /// not due.
  std::optional<PlannedPath> plan(double stamp_s, const ros::RigidTransform& T_W_S);
  /// The occupied components of every keyframe so far.
  std::vector<Ellipsoid> occupied_ellipsoids() const;
  /// Centres of the local grid's occupied cells, x y z interleaved.
  std::vector<float> occupied_cells() const;
  /// Writes the map (a .gmmx file of every keyframe) to path; throws std::runtime_error on failure.
  void save(const std::string& path) const;
  std::size_t keyframes() const;
  std::size_t scans() const;
  std::string backend() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gmmx::node
