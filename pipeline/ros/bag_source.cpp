#include "pipeline/ros/bag_source.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "pipeline/io/input_limits.h"
#include "pipeline/ros/cloud_frame.h"

namespace gmmx::ros {
namespace {

BagReaderOptions reader_options(const BagSourceOptions& o) {
  BagReaderOptions r;
  r.cloud_topic = o.cloud_topic;
  r.pose_topic = o.pose_topic;
  r.fixed_frame = o.fixed_frame;
  r.base_frame = o.base_frame;
  r.temp_dir = o.temp_dir;
  if (o.extrinsic) {
    r.has_extrinsic = true;
    const Eigen::Vector3d t = o.extrinsic->translation();
    const Eigen::Quaterniond q(o.extrinsic->rotation());
    r.extrinsic = RigidTransform{{t.x(), t.y(), t.z()}, {q.w(), q.x(), q.y(), q.z()}};
  }
  return r;
}

}  // namespace

Pose pose_from_xyz_wxyz(const std::vector<double>& v, const std::string& option) {
  if (v.size() != 7) throw std::invalid_argument(option + ": expected 7 numbers x,y,z,qw,qx,qy,qz");
  Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
  if (!(std::abs(q.norm() - 1.0) <= 1e-3))
    throw std::invalid_argument(option + ": the quaternion (qw,qx,qy,qz) has length " + io::short_number(q.norm()) +
                                ", not 1 (within 1e-3)");
  Pose T = Pose::Identity();
  T.translate(Eigen::Vector3d(v[0], v[1], v[2]));
  T.rotate(q.normalized());
  return T;
}

BagSource::BagSource(const std::string& path, const BagSourceOptions& options) : reader_(path, reader_options(options)) {}

std::optional<Frame> BagSource::next() {
  io::PointCloud2 cloud;
  RigidTransform T;
  if (!reader_.next(&cloud, &T)) return std::nullopt;
  std::size_t dropped = 0;
  Frame f = cloud_frame(cloud, T, &dropped);
  f.sequence = reader_.clouds_read() - 1;
  dropped_ += dropped;
  last_stamp_ = cloud.stamp_s;
  return f;
}

}  // namespace gmmx::ros
