#pragma once
// A ROS scan as the onboard module takes it: a sensor_msgs/PointCloud2 and its sensor pose as a
// Frame. Shared by the bag source (pipeline/ros/bag_source.cpp) and gmmx_node's core.
#include <cstddef>
#include <cstdio>
#include <string>
#include <utility>

#include <Eigen/Geometry>

#include "pipeline/io/input_limits.h"
#include "pipeline/io/pointcloud2.h"
#include "pipeline/ros/bag_reader.h"
#include "pipeline/types.h"

namespace gmmx::ros {

/// A transform of the bag or of tf as a Pose; the quaternion (w, x, y, z) is normalised.
inline Pose to_pose(const RigidTransform& T) {
  Pose p = Pose::Identity();
  p.translate(Eigen::Vector3d(T.t[0], T.t[1], T.t[2]));
  p.rotate(Eigen::Quaterniond(T.q[0], T.q[1], T.q[2], T.q[3]).normalized());
  return p;
}

/// The cloud's points (io::decode_pointcloud2, in the cloud's frame) at its stamp with pose T_W_S;
/// sequence is left 0. Throws io::FormatError naming "<topic> at <stamp> s" for a bad cloud or a
/// pose that is not finite or beyond the coordinate limit. dropped: the non-finite points left out.
inline Frame cloud_frame(const io::PointCloud2& cloud, const RigidTransform& T_W_S, std::size_t* dropped = nullptr) {
  char at[64];
  std::snprintf(at, sizeof at, " at %.9f s", cloud.stamp_s);
  const std::string name = cloud.topic + at;
  io::DecodedCloud d = io::decode_pointcloud2(cloud, name);
  Frame f;
  f.t = cloud.stamp_s;
  f.T_W_S = to_pose(T_W_S);
  if (!f.T_W_S.matrix().allFinite() || !io::is_coordinate(f.T_W_S.translation().cwiseAbs().maxCoeff()))
    throw io::FormatError(name + ": the sensor pose is not finite or beyond the coordinate limit");
  f.points = std::move(d.points);
  if (dropped) *dropped = d.dropped_non_finite;
  return f;
}

}  // namespace gmmx::ros
