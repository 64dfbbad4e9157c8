#pragma once
// Reading ROS 1 bags with Debian's librosbag-dev (rosbag_storage) and tf2 (libtf2-dev): the clouds
// of one sensor_msgs/PointCloud2 topic, each with the sensor pose at its stamp (docs/ros.md).
//
// This header (and pipeline/io/pointcloud2.h, which it uses) is ROS-free and C++17, because ROS 1's message headers compile only as C++17 (they use
// std::allocator<void>::rebind, gone in C++20): bag_reader.cpp is the only translation unit that
// sees ROS, and bag_source.h turns what it returns into gmmx frames.
//
// Poses, one of:
//  - a pose topic (nav_msgs/Odometry, geometry_msgs/PoseStamped or PoseWithCovarianceStamped):
//    the sensor's pose, or with an extrinsic the pose of the body that carries the sensor (T_W_S =
//    T_W_B * extrinsic), interpolated at each cloud's stamp (tf2's linear/slerp interpolation);
//  - tf (/tf and /tf_static): the cloud's frame in the fixed frame at the cloud's stamp; when the
//    cloud's frame is not in tf, base_frame in the fixed frame times the extrinsic.
// A cloud whose stamp lies before the first or after the last pose it needs is skipped (counted):
// recordings start and end with clouds whose poses were not yet, or no longer, published.
// Errors (BagError) name the bag, topic, type and time: a missing topic (the bag's topics are
// listed), a wrong message type, frames tf cannot connect, cloud or pose stamps that go back.
// A bag without index (a recording cut off, a truncated copy) is reindexed into a temporary copy
// with Debian's `rosbag reindex` when that tool is installed, which recovers every complete chunk;
// recovered() then says so.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/io/pointcloud2.h"

namespace gmmx::ros {

class BagError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A rigid transform: translation (m) and unit quaternion (w, x, y, z).
struct RigidTransform {
  double t[3] = {0.0, 0.0, 0.0};
  double q[4] = {1.0, 0.0, 0.0, 0.0};
};

struct BagReaderOptions {
  std::string cloud_topic;
  std::string pose_topic;   ///< non-empty: poses from this topic, else from tf
  std::string fixed_frame;  ///< tf: the world frame
  std::string base_frame = "base_link";  ///< tf: the frame the extrinsic is relative to
  bool has_extrinsic = false;
  RigidTransform extrinsic;  ///< T_B_S: the sensor in the body (pose topic's child, or base_frame)
  /// Directory for the reindexed copy of a bag without index ("": the system's temporary directory).
  std::string temp_dir;
};

class BagReader {
 public:
  /// Opens the bag, checks topics and types and loads every pose or tf message. Throws BagError.
  BagReader(const std::string& path, const BagReaderOptions& options);
  ~BagReader();
  BagReader(const BagReader&) = delete;
  BagReader& operator=(const BagReader&) = delete;

  /// The next cloud with T_W_S at its stamp; false at the end. Throws BagError.
  bool next(io::PointCloud2* cloud, RigidTransform* T_W_S);
  /// Clouds on the topic in all (including skipped ones).
  std::size_t cloud_count() const;
  /// Clouds read so far, skipped ones included (the last one returned is number clouds_read() - 1).
  std::size_t clouds_read() const;
  /// Clouds skipped so far because their stamp lies outside the poses (see the file comment).
  std::size_t skipped_outside_poses() const;
  /// True if the bag had no index and was read from a reindexed copy.
  bool recovered() const;
  /// One line: the bag, topics and where the poses come from.
  std::string describe() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gmmx::ros
