// gmmx_node: the onboard GMM mapping as a ROS 1 node (docs/ros.md). Subscribes to a PointCloud2
// topic (cloud_in) and tf; publishes each keyframe's link message (~keyframes), the occupied GMM
// ellipsoids as a MarkerArray (~occupied_gmm, rviz shows the map as the paper's Fig. 8 does) and
// the local grid's occupied cells as a PointCloud2 (~local_grid) and, with ~planner/enabled, the
// chosen motion primitive as a nav_msgs/Path (~path); ~save_map (std_srvs/Empty) and shutdown write
// the map to ~save_path. Built as C++17 (ROS 1 headers): the mapping lives in
// node_core.h behind a ROS-free interface.
#include <signal.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <memory>
#include <optional>
#include <string>

#include <nav_msgs/Path.h>
#include <ros/ros.h>
#include <sensor_msgs/PointCloud2.h>
#include <sensor_msgs/point_cloud2_iterator.h>
#include <std_msgs/UInt8MultiArray.h>
#include <std_srvs/Empty.h>
#include <tf2/buffer_core.h>
#include <tf2/exceptions.h>
#include <tf2_msgs/TFMessage.h>
#include <visualization_msgs/MarkerArray.h>

#include "tools/gmmx_node/node_core.h"

namespace {

gmmx::io::PointCloud2 to_gmmx(const sensor_msgs::PointCloud2& m, const std::string& topic) {
  gmmx::io::PointCloud2 c;
  c.topic = topic;
  c.frame_id = m.header.frame_id;
  c.stamp_s = m.header.stamp.toSec();
  c.height = m.height;
  c.width = m.width;
  c.point_step = m.point_step;
  c.row_step = m.row_step;
  c.is_bigendian = m.is_bigendian != 0;
  c.is_dense = m.is_dense != 0;
  for (const auto& f : m.fields) c.fields.push_back({f.name, f.offset, f.datatype, f.count});
  c.data = m.data;
  return c;
}

class GmmxNode {
 public:
  GmmxNode(ros::NodeHandle& nh, ros::NodeHandle& pnh) : tf_(ros::Duration(60.0)) {
    gmmx::node::NodeParams p;
    pnh.param<std::string>("frame_id", frame_id_, "map");
    pnh.param("sensor_model/max_range", p.r_max_m, p.r_max_m);
    pnh.param("windows", p.windows, p.windows);
    pnh.param("components", p.components, p.components);
    pnh.param("resolution", p.resolution_m, p.resolution_m);
    pnh.param("keyframe_box/x", p.keyframe_half_extent_m[0], p.keyframe_half_extent_m[0]);
    pnh.param("keyframe_box/y", p.keyframe_half_extent_m[1], p.keyframe_half_extent_m[1]);
    pnh.param("keyframe_box/z", p.keyframe_half_extent_m[2], p.keyframe_half_extent_m[2]);
    int seed = static_cast<int>(p.seed);
    pnh.param("seed", seed, seed);
    p.seed = static_cast<std::uint64_t>(seed);
    pnh.param<std::string>("backend", p.backend, p.backend);
    pnh.param("threads", p.threads, p.threads);
    pnh.param<std::string>("save_path", save_path_, "");
    pnh.param("queue_size", queue_size_, 10);
    pnh.param("publish_grid", publish_grid_, true);
    pnh.param("planner/enabled", p.planner, p.planner);
    pnh.param("planner/period", p.plan_period_s, p.plan_period_s);
    pnh.param("planner/path_step", p.path_step_s, p.path_step_s);
    const char* axes[] = {"x", "y", "z"};
    for (int a = 0; a < 3; ++a) {
      pnh.param(std::string("bounds/min_") + axes[a], p.bounds_min[a], p.bounds_min[a]);
      pnh.param(std::string("bounds/max_") + axes[a], p.bounds_max[a], p.bounds_max[a]);
    }
    core_ = std::make_unique<gmmx::node::NodeCore>(p);

    keyframes_pub_ = pnh.advertise<std_msgs::UInt8MultiArray>("keyframes", 100);
    markers_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("occupied_gmm", 100);
    grid_pub_ = pnh.advertise<sensor_msgs::PointCloud2>("local_grid", 1);
    if (p.planner) path_pub_ = pnh.advertise<nav_msgs::Path>("path", 10);
    save_srv_ = pnh.advertiseService("save_map", &GmmxNode::on_save, this);
    cloud_sub_ = nh.subscribe("cloud_in", static_cast<std::uint32_t>(queue_size_), &GmmxNode::on_cloud, this);
    tf_sub_ = nh.subscribe("/tf", 1000, &GmmxNode::on_tf, this);
    tf_static_sub_ = nh.subscribe("/tf_static", 1000, &GmmxNode::on_tf_static, this);
    ROS_INFO("gmmx_node: mapping %s in frame '%s' (r_max %.2f m, W %d, M %d, backend %s, planner %s)",
             cloud_sub_.getTopic().c_str(), frame_id_.c_str(), p.r_max_m, p.windows, p.components, core_->backend().c_str(),
             p.planner ? "on" : "off");
  }

  void save() {
    if (save_path_.empty()) return;
    try {
      core_->save(save_path_);
      ROS_INFO("gmmx_node: saved %zu keyframes to %s", core_->keyframes(), save_path_.c_str());
    } catch (const std::exception& e) {
      ROS_ERROR("gmmx_node: cannot save the map: %s", e.what());
    }
  }

 private:
  void on_tf_message(const tf2_msgs::TFMessage& m, bool is_static) {
    for (const auto& t : m.transforms) tf_.setTransform(t, is_static ? "/tf_static" : "/tf", is_static);
    drain();
  }
  void on_tf(const tf2_msgs::TFMessage::ConstPtr& m) { on_tf_message(*m, false); }
  void on_tf_static(const tf2_msgs::TFMessage::ConstPtr& m) { on_tf_message(*m, true); }

  void on_cloud(const sensor_msgs::PointCloud2::ConstPtr& m) {
    pending_.push_back(m);
    drain();
    if (pending_.size() > static_cast<std::size_t>(queue_size_)) {
      ROS_WARN("gmmx_node: no transform %s -> %s at %.3f s: cloud dropped", pending_.front()->header.frame_id.c_str(),
               frame_id_.c_str(), pending_.front()->header.stamp.toSec());
      pending_.pop_front();
    }
  }

  /// Maps the waiting clouds, oldest first, while tf has their poses (a cloud can arrive before the
  /// transform at its stamp).
  void drain() {
    while (!pending_.empty()) {
      const sensor_msgs::PointCloud2& m = *pending_.front();
      geometry_msgs::TransformStamped T;
      try {
        T = tf_.lookupTransform(frame_id_, m.header.frame_id, m.header.stamp);
      } catch (const tf2::TransformException&) {
        return;
      }
      map(m, T);
      pending_.pop_front();
    }
  }

  void map(const sensor_msgs::PointCloud2& m, const geometry_msgs::TransformStamped& T) {
    gmmx::ros::RigidTransform pose;
    pose.t[0] = T.transform.translation.x;
    pose.t[1] = T.transform.translation.y;
    pose.t[2] = T.transform.translation.z;
    pose.q[0] = T.transform.rotation.w;
    pose.q[1] = T.transform.rotation.x;
    pose.q[2] = T.transform.rotation.y;
    pose.q[3] = T.transform.rotation.z;
    std::vector<gmmx::node::KeyframeMessage> sent;
    std::optional<gmmx::node::PlannedPath> path;
    try {
      sent = core_->insert(to_gmmx(m, cloud_sub_.getTopic()), pose);
      path = core_->plan(m.header.stamp.toSec(), pose);
    } catch (const std::exception& e) {
      ROS_ERROR("gmmx_node: %s", e.what());
      return;
    }
    if (path) publish_path(m.header.stamp, *path);
    for (const auto& k : sent) {
      std_msgs::UInt8MultiArray msg;
      std_msgs::MultiArrayDimension dim;
      dim.label = "gmmx link message, keyframe " + std::to_string(k.id);
      dim.size = static_cast<std::uint32_t>(k.bytes.size());
      dim.stride = dim.size;
      msg.layout.dim.push_back(dim);
      msg.data = k.bytes;
      keyframes_pub_.publish(msg);
    }
    if (!sent.empty()) publish_markers(m.header.stamp, sent.front().id);
    if (publish_grid_) publish_grid(m.header.stamp);
  }

  /// The new keyframe's occupied components; markers of earlier keyframes stay in rviz (ids are
  /// unique per keyframe namespace).
  void publish_markers(const ros::Time& stamp, std::uint64_t first_new) {
    visualization_msgs::MarkerArray arr;
    int id = 0;
    for (const auto& e : core_->occupied_ellipsoids()) {
      if (e.keyframe < first_new) continue;
      visualization_msgs::Marker mk;
      mk.header.frame_id = frame_id_;
      mk.header.stamp = stamp;
      mk.ns = "keyframe_" + std::to_string(e.keyframe);
      mk.id = id++;
      mk.type = visualization_msgs::Marker::SPHERE;
      mk.action = visualization_msgs::Marker::ADD;
      mk.pose.position.x = e.center[0];
      mk.pose.position.y = e.center[1];
      mk.pose.position.z = e.center[2];
      mk.pose.orientation.w = e.q[0];
      mk.pose.orientation.x = e.q[1];
      mk.pose.orientation.y = e.q[2];
      mk.pose.orientation.z = e.q[3];
      mk.scale.x = std::max(e.scale[0], 1e-3);
      mk.scale.y = std::max(e.scale[1], 1e-3);
      mk.scale.z = std::max(e.scale[2], 1e-3);
      // Colour by height (as octomap_server's), opaque.
      const double h = std::fmod(std::abs(e.center[2]) / 4.0, 1.0);
      mk.color.r = static_cast<float>(h);
      mk.color.g = static_cast<float>(1.0 - h);
      mk.color.b = 0.5f;
      mk.color.a = 1.0f;
      arr.markers.push_back(mk);
    }
    markers_pub_.publish(arr);
  }

  /// The planned primitive in the map frame: each pose stamped at the cloud's stamp plus its time
  /// along the primitive, oriented by its yaw.
  void publish_path(const ros::Time& stamp, const gmmx::node::PlannedPath& path) {
    nav_msgs::Path msg;
    msg.header.frame_id = frame_id_;
    msg.header.stamp = stamp;
    for (const auto& q : path.poses) {
      geometry_msgs::PoseStamped ps;
      ps.header.frame_id = frame_id_;
      ps.header.stamp = stamp + ros::Duration(q.t);
      ps.pose.position.x = q.position[0];
      ps.pose.position.y = q.position[1];
      ps.pose.position.z = q.position[2];
      ps.pose.orientation.w = std::cos(0.5 * q.yaw);
      ps.pose.orientation.z = std::sin(0.5 * q.yaw);
      msg.poses.push_back(ps);
    }
    if (path.stopped) ROS_WARN("gmmx_node: no feasible motion primitive at %.3f s: stopping", stamp.toSec());
    path_pub_.publish(msg);
  }

  void publish_grid(const ros::Time& stamp) {
    if (grid_pub_.getNumSubscribers() == 0) return;
    const std::vector<float> xyz = core_->occupied_cells();
    sensor_msgs::PointCloud2 c;
    c.header.frame_id = frame_id_;
    c.header.stamp = stamp;
    sensor_msgs::PointCloud2Modifier mod(c);
    mod.setPointCloud2FieldsByString(1, "xyz");
    mod.resize(xyz.size() / 3);
    sensor_msgs::PointCloud2Iterator<float> x(c, "x"), y(c, "y"), z(c, "z");
    for (std::size_t i = 0; i < xyz.size(); i += 3, ++x, ++y, ++z) {
      *x = xyz[i];
      *y = xyz[i + 1];
      *z = xyz[i + 2];
    }
    grid_pub_.publish(c);
  }

  bool on_save(std_srvs::Empty::Request&, std_srvs::Empty::Response&) {
    if (save_path_.empty()) {
      ROS_WARN("gmmx_node: ~save_path is not set: nothing saved");
      return false;
    }
    save();
    return true;
  }

  tf2::BufferCore tf_;
  std::unique_ptr<gmmx::node::NodeCore> core_;
  std::string frame_id_, save_path_;
  int queue_size_ = 10;
  bool publish_grid_ = true;
  std::deque<sensor_msgs::PointCloud2::ConstPtr> pending_;
  ros::Publisher keyframes_pub_, markers_pub_, grid_pub_, path_pub_;
  ros::ServiceServer save_srv_;
  ros::Subscriber cloud_sub_, tf_sub_, tf_static_sub_;
};

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "gmmx_node");
  ros::NodeHandle nh, pnh("~");
  std::unique_ptr<GmmxNode> node;
  try {
    node = std::make_unique<GmmxNode>(nh, pnh);
  } catch (const std::exception& e) {
    ROS_FATAL("gmmx_node: %s", e.what());
    return 1;
  }
  ros::spin();  // until SIGINT / rosnode kill: then the map is saved
  node->save();
  return 0;
}
