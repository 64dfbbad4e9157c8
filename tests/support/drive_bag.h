#pragma once
// The cave drive of tests/support/map_reference.h as a ROS bag (for the bag and node tests; built
// with ROS only): clouds on /points in frame "lidar" laid out by sensor_msgs' own modifier, with
// poses on a pose topic of each type or on tf.

#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/io/pointcloud2.h"
#include "pipeline/ros/bag_reader.h"
#include "pipeline/types.h"

namespace gmmx::test {

/// ROS stamps of the drive: a realistic epoch (ROS time 0 means "latest" to tf2).
constexpr double kEpoch = 1.7e9;
/// ROS stamps are integer nanoseconds: times come back within this.
constexpr double kStampTolerance = 1e-6;

enum class Poses {
  Odometry,            ///< nav_msgs/Odometry on /odom, map -> lidar
  PoseStamped,         ///< geometry_msgs/PoseStamped on /pose
  PoseWithCovariance,  ///< geometry_msgs/PoseWithCovarianceStamped on /pose
  TfWithStatic,        ///< /tf map -> base_link, /tf_static base_link -> lidar (extrinsic())
  TfBaseOnly,          ///< /tf map -> base_link only: lidar is not in tf
};
const char* name_of(Poses p);

ros::RigidTransform rigid(const Pose& T);
/// Points as a PointCloud2 (x y z intensity float32, sensor_msgs' layout).
io::PointCloud2 cloud_of(const Points& p, const std::string& frame, double stamp);
/// The sensor in the body frame for the tf bags: 0.3 m up and forward, pitched 10 degrees.
Pose extrinsic();
/// Writes the first `frames` (0: all) frames of the cave drive; chunk_bytes: rosbag's chunk threshold.
void write_drive_bag(const std::string& path, Poses poses, std::size_t frames = 0, std::uint32_t chunk_bytes = 0);
/// The drive's first n (0: all) frames with their bag stamps.
std::vector<Frame> stamped_frames(std::size_t n = 0);

}  // namespace gmmx::test
