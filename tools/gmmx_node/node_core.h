#pragma once
// The gmmx ROS node's mapping, apart from ROS (docs/ros.md): the onboard module (planner off) fed
// PointCloud2 messages at their sensor poses, and what the node publishes from it: each keyframe's
// link message, the occupied GMM components as ellipsoids, the local grid's occupied cells.
// This header is ROS-free C++17 like pipeline/ros/bag_reader.h: gmmx_node.cpp (roscpp, C++17)
// includes it, node_core.cpp (C++20) implements it.

#include <cstddef>
#include <cstdint>
#include <memory>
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
