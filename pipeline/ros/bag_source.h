#pragma once
// A Source (pipeline/sim/source.h) over a ROS 1 bag: the clouds of one sensor_msgs/PointCloud2 topic
// (any field layout, pipeline/io/pointcloud2.h) with sensor poses from a pose topic or tf
// (pipeline/ros/bag_reader.h, docs/ros.md). Frame::t is the cloud's header stamp (ROS time, s),
// Frame::sequence its index on the topic; points stay in the cloud's frame. Built only when
// librosbag-dev and libtf2-dev are present (GMMX_HAVE_ROSBAG).

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/ros/bag_reader.h"
#include "pipeline/sim/source.h"

namespace gmmx::ros {

struct BagSourceOptions {
  std::string cloud_topic;
  std::string pose_topic;   ///< non-empty: poses from this topic, else from tf
  std::string fixed_frame;  ///< tf: the world frame
  std::string base_frame = "base_link";
  std::optional<Pose> extrinsic;  ///< T_B_S (see BagReaderOptions::extrinsic)
  std::string temp_dir;           ///< for the reindexed copy of a bag without index
};

/// x,y,z,qw,qx,qy,qz as a pose; the quaternion is normalised when within 1e-3 of unit length.
/// Throws std::invalid_argument naming `option` otherwise or on a wrong count.
Pose pose_from_xyz_wxyz(const std::vector<double>& v, const std::string& option);

class BagSource final : public sim::Source {
 public:
  /// Throws BagError (topics, types, poses) as BagReader does.
  BagSource(const std::string& path, const BagSourceOptions& options);
  std::optional<Frame> next() override;
  std::optional<std::size_t> size() const override { return reader_.cloud_count(); }
  std::string describe() const override { return reader_.describe(); }

  std::size_t skipped_outside_poses() const { return reader_.skipped_outside_poses(); }
  /// Non-finite points (organised clouds' missing returns) dropped over the clouds read so far.
  std::size_t dropped_non_finite() const { return dropped_; }
  bool recovered() const { return reader_.recovered(); }
  /// Stamp of the last cloud read (where a recovered bag's data ended).
  double last_stamp_s() const { return last_stamp_; }

 private:
  BagReader reader_;
  std::size_t dropped_ = 0;
  double last_stamp_ = 0.0;
};

}  // namespace gmmx::ros
