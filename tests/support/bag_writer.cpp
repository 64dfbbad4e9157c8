// The tests' bag writer: the only test code that sees ROS (C++17, see bag_writer.h).
#include "support/bag_writer.h"

#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <nav_msgs/Odometry.h>
#include <rosbag/bag.h>
#include <sensor_msgs/PointCloud2.h>
#include <sensor_msgs/point_cloud2_iterator.h>
#include <std_msgs/String.h>
#include <tf2_msgs/TFMessage.h>

namespace gmmx::test {
namespace {

geometry_msgs::Pose to_msg(const ros::RigidTransform& T) {
  geometry_msgs::Pose p;
  p.position.x = T.t[0];
  p.position.y = T.t[1];
  p.position.z = T.t[2];
  p.orientation.w = T.q[0];
  p.orientation.x = T.q[1];
  p.orientation.y = T.q[2];
  p.orientation.z = T.q[3];
  return p;
}

}  // namespace

struct BagWriter::Impl {
  rosbag::Bag bag;
};

BagWriter::BagWriter(const std::string& path, bool compress, std::uint32_t chunk_bytes) : impl_(std::make_unique<Impl>()) {
  impl_->bag.open(path, rosbag::bagmode::Write);
  if (compress) impl_->bag.setCompression(rosbag::compression::BZ2);
  if (chunk_bytes > 0) impl_->bag.setChunkThreshold(chunk_bytes);
}

BagWriter::~BagWriter() { close(); }

void BagWriter::close() { impl_->bag.close(); }

void BagWriter::cloud_at(const std::string& topic, const io::PointCloud2& c, double record_s) {
  sensor_msgs::PointCloud2 m;
  m.header.frame_id = c.frame_id;
  m.header.stamp = ::ros::Time(c.stamp_s);
  m.height = c.height;
  m.width = c.width;
  m.point_step = c.point_step;
  m.row_step = c.row_step;
  m.is_bigendian = c.is_bigendian;
  m.is_dense = c.is_dense;
  for (const auto& f : c.fields) {
    sensor_msgs::PointField pf;
    pf.name = f.name;
    pf.offset = f.offset;
    pf.datatype = f.datatype;
    pf.count = f.count;
    m.fields.push_back(pf);
  }
  m.data = c.data;
  impl_->bag.write(topic, ::ros::Time(record_s), m);
}

void BagWriter::pose_at(const std::string& topic, PoseMessage type, const std::string& frame_id, const std::string& child,
                        double stamp_s, double record_s, const ros::RigidTransform& T) {
  const ::ros::Time record(record_s);
  std_msgs::Header h;
  h.frame_id = frame_id;
  h.stamp = ::ros::Time(stamp_s);
  switch (type) {
    case PoseMessage::Odometry: {
      nav_msgs::Odometry m;
      m.header = h;
      m.child_frame_id = child;
      m.pose.pose = to_msg(T);
      impl_->bag.write(topic, record, m);
      break;
    }
    case PoseMessage::PoseStamped: {
      geometry_msgs::PoseStamped m;
      m.header = h;
      m.pose = to_msg(T);
      impl_->bag.write(topic, record, m);
      break;
    }
    case PoseMessage::PoseWithCovarianceStamped: {
      geometry_msgs::PoseWithCovarianceStamped m;
      m.header = h;
      m.pose.pose = to_msg(T);
      impl_->bag.write(topic, record, m);
      break;
    }
  }
}

void BagWriter::tf(double stamp_s, const std::string& parent, const std::string& child, const ros::RigidTransform& T,
                   bool is_static) {
  geometry_msgs::TransformStamped t;
  t.header.stamp = ::ros::Time(stamp_s);
  t.header.frame_id = parent;
  t.child_frame_id = child;
  const geometry_msgs::Pose p = to_msg(T);
  t.transform.translation.x = p.position.x;
  t.transform.translation.y = p.position.y;
  t.transform.translation.z = p.position.z;
  t.transform.rotation = p.orientation;
  tf2_msgs::TFMessage m;
  m.transforms.push_back(t);
  impl_->bag.write(is_static ? "/tf_static" : "/tf", t.header.stamp, m);
}

void BagWriter::text(const std::string& topic, double stamp_s, const std::string& data) {
  std_msgs::String m;
  m.data = data;
  impl_->bag.write(topic, ::ros::Time(stamp_s), m);
}

io::PointCloud2 ros_encoded_cloud(const std::vector<float>& xyz, const std::vector<float>& intensity) {
  sensor_msgs::PointCloud2 m;
  sensor_msgs::PointCloud2Modifier mod(m);
  mod.setPointCloud2Fields(4, "x", 1, sensor_msgs::PointField::FLOAT32, "y", 1, sensor_msgs::PointField::FLOAT32, "z", 1,
                           sensor_msgs::PointField::FLOAT32, "intensity", 1, sensor_msgs::PointField::FLOAT32);
  const std::size_t n = xyz.size() / 3;
  mod.resize(n);
  sensor_msgs::PointCloud2Iterator<float> x(m, "x"), y(m, "y"), z(m, "z"), in(m, "intensity");
  for (std::size_t i = 0; i < n; ++i, ++x, ++y, ++z, ++in) {
    *x = xyz[3 * i];
    *y = xyz[3 * i + 1];
    *z = xyz[3 * i + 2];
    *in = intensity[i];
  }
  io::PointCloud2 c;
  c.height = m.height;
  c.width = m.width;
  c.point_step = m.point_step;
  c.row_step = m.row_step;
  c.is_bigendian = m.is_bigendian;
  c.is_dense = m.is_dense;
  for (const auto& f : m.fields) c.fields.push_back({f.name, f.offset, f.datatype, f.count});
  c.data = m.data;
  return c;
}

}  // namespace gmmx::test
