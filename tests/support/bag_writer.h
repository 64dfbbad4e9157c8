#pragma once
// Writing ROS 1 bags in tests with rosbag's own writer (rosbag::Bag, Debian librosbag-dev): clouds,
// poses of each supported type, tf and tf_static, and messages of a wrong type. Like
// pipeline/ros/bag_reader.h, this header is ROS-free C++17; bag_writer.cpp alone sees ROS.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/io/pointcloud2.h"
#include "pipeline/ros/bag_reader.h"

namespace gmmx::test {

enum class PoseMessage { Odometry, PoseStamped, PoseWithCovarianceStamped };

class BagWriter {
 public:
  /// compress: bz2-compressed chunks (rosbag's --bz2) instead of plain ones; chunk_bytes: rosbag's
  /// chunk threshold (0: its default, 768 KiB).
  explicit BagWriter(const std::string& path, bool compress = false, std::uint32_t chunk_bytes = 0);
  ~BagWriter();
  BagWriter(const BagWriter&) = delete;
  BagWriter& operator=(const BagWriter&) = delete;

  /// A sensor_msgs/PointCloud2 (cloud.topic is ignored), recorded at its stamp (or at record_s).
  void cloud(const std::string& topic, const io::PointCloud2& cloud) { cloud_at(topic, cloud, cloud.stamp_s); }
  void cloud_at(const std::string& topic, const io::PointCloud2& cloud, double record_s);
  /// A pose message: header (frame_id, stamp), pose T (and child_frame_id for Odometry).
  void pose(const std::string& topic, PoseMessage type, const std::string& frame_id, const std::string& child,
            double stamp_s, const ros::RigidTransform& T) {
    pose_at(topic, type, frame_id, child, stamp_s, stamp_s, T);
  }
  /// The same, recorded at record_s (a bag orders messages by record time, not by stamp).
  void pose_at(const std::string& topic, PoseMessage type, const std::string& frame_id, const std::string& child,
               double stamp_s, double record_s, const ros::RigidTransform& T);
  /// One transform parent -> child on /tf (or /tf_static).
  void tf(double stamp_s, const std::string& parent, const std::string& child, const ros::RigidTransform& T,
          bool is_static = false);
  /// A std_msgs/String on topic (a message of the wrong type for every reader).
  void text(const std::string& topic, double stamp_s, const std::string& data);
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The cloud as sensor_msgs' own PointCloud2Modifier lays out "xyz" plus an intensity field and
/// PointCloud2Iterator fills it: the reference encoding of the decoder tests.
io::PointCloud2 ros_encoded_cloud(const std::vector<float>& xyz, const std::vector<float>& intensity);

}  // namespace gmmx::test
