// The only translation unit of the bag reader that sees ROS (compiled as C++17: see bag_reader.h).
#include "pipeline/ros/bag_reader.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <optional>
#include <sstream>

#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TransformStamped.h>
#include <nav_msgs/Odometry.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2/LinearMath/Transform.h>
#include <tf2/buffer_core.h>
#include <tf2/exceptions.h>
#include <tf2_msgs/TFMessage.h>

namespace gmmx::ros {
namespace {

namespace fs = std::filesystem;

constexpr const char* kCloudType = "sensor_msgs/PointCloud2";
constexpr const char* kTfType = "tf2_msgs/TFMessage";
/// The child frame the pose topic's poses are stored under in the tf buffer.
constexpr const char* kPoseFrame = "gmmx/pose_topic";

std::string stamp_text(double s) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.9f s", s);
  return buf;
}

bool is_pose_type(const std::string& t) {
  return t == "nav_msgs/Odometry" || t == "geometry_msgs/PoseStamped" || t == "geometry_msgs/PoseWithCovarianceStamped";
}

tf2::Transform to_tf(const RigidTransform& r) {
  return tf2::Transform(tf2::Quaternion(r.q[1], r.q[2], r.q[3], r.q[0]), tf2::Vector3(r.t[0], r.t[1], r.t[2]));
}

RigidTransform from_tf(const tf2::Transform& t) {
  RigidTransform r;
  const tf2::Vector3 o = t.getOrigin();
  const tf2::Quaternion q = t.getRotation();
  r.t[0] = o.x();
  r.t[1] = o.y();
  r.t[2] = o.z();
  r.q[0] = q.w();
  r.q[1] = q.x();
  r.q[2] = q.y();
  r.q[3] = q.z();
  return r;
}

tf2::Transform to_tf(const geometry_msgs::Transform& m) {
  return tf2::Transform(tf2::Quaternion(m.rotation.x, m.rotation.y, m.rotation.z, m.rotation.w),
                        tf2::Vector3(m.translation.x, m.translation.y, m.translation.z));
}

geometry_msgs::TransformStamped pose_as_transform(const std_msgs::Header& h, const geometry_msgs::Pose& p,
                                                  const std::string& parent) {
  geometry_msgs::TransformStamped t;
  t.header.stamp = h.stamp;
  t.header.frame_id = parent;
  t.child_frame_id = kPoseFrame;
  t.transform.translation.x = p.position.x;
  t.transform.translation.y = p.position.y;
  t.transform.translation.z = p.position.z;
  t.transform.rotation = p.orientation;
  return t;
}

/// The rosbag command line, if installed (python3-rosbag), for reindexing.
std::optional<std::string> rosbag_tool() {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "/usr/bin");
  std::string d;
  while (std::getline(dirs, d, ':'))
    if (!d.empty() && ::access((fs::path(d) / "rosbag").c_str(), X_OK) == 0) return (fs::path(d) / "rosbag").string();
  return std::nullopt;
}

/// Runs `rosbag reindex --output-dir out bag` without a shell; true on exit status 0.
bool reindex(const std::string& tool, const std::string& bag, const std::string& out) {
  std::vector<std::string> args{tool, "reindex", "--output-dir", out, bag};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) return false;
  if (pid == 0) {
    // Only async-signal-safe calls between fork and exec (the parent may run threads).
    const int null = ::open("/dev/null", O_WRONLY);
    if (null >= 0) {
      ::dup2(null, 1);
      ::dup2(null, 2);
    }
    ::execv(tool.c_str(), argv.data());
    ::_exit(127);
  }
  int status = 0;
  if (::waitpid(pid, &status, 0) != pid) return false;
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

}  // namespace

struct BagReader::Impl {
  std::string path;
  BagReaderOptions opt;
  std::unique_ptr<rosbag::Bag> bag = std::make_unique<rosbag::Bag>();
  std::string recovered_dir;  // the reindexed copy's directory, removed at the end
  std::map<std::string, std::string> topic_types;
  std::unique_ptr<tf2::BufferCore> tf;
  std::string pose_parent;
  std::unique_ptr<rosbag::View> clouds;
  rosbag::View::iterator it;
  std::size_t count = 0, skipped = 0, read = 0;
  double last_stamp = -1.0;

  ~Impl() {
    clouds.reset();
    bag->close();
    if (!recovered_dir.empty()) {
      std::error_code ec;
      fs::remove_all(recovered_dir, ec);
    }
  }

  std::string where(const std::string& topic) const { return path + ": topic " + topic; }

  void open() {
    try {
      bag->open(path, rosbag::bagmode::Read);
      return;
    } catch (const rosbag::BagException& e) {
      const std::string first = e.what();
      const auto tool = rosbag_tool();
      if (!tool)
        throw BagError(path + ": cannot read it as a ROS 1 bag (" + first +
                       "); if it was cut off, `rosbag reindex` (python3-rosbag) can recover its complete chunks");
      const fs::path base = opt.temp_dir.empty() ? fs::temp_directory_path() : fs::path(opt.temp_dir);
      std::string tmpl = (base / "gmmx-reindex-XXXXXX").string();
      if (!::mkdtemp(tmpl.data())) throw BagError(path + ": " + first + " (and no temporary directory for reindexing)");
      recovered_dir = tmpl;
      const std::string copy = (fs::path(recovered_dir) / fs::path(path).filename()).string();
      if (!reindex(*tool, path, recovered_dir) || !fs::exists(copy))
        throw BagError(path + ": cannot read it as a ROS 1 bag (" + first + "), and `rosbag reindex` could not recover it");
      try {
        bag = std::make_unique<rosbag::Bag>();  // a Bag that failed to open stays unusable
        bag->open(copy, rosbag::bagmode::Read);
      } catch (const rosbag::BagException& e2) {
        throw BagError(path + ": the reindexed copy cannot be read either (" + std::string(e2.what()) + ")");
      }
    }
  }

  std::string topic_list() const {
    std::string s;
    for (const auto& [t, type] : topic_types) s += (s.empty() ? "" : ", ") + t + " [" + type + "]";
    return s.empty() ? "none" : s;
  }

  void check_topic(const std::string& topic, const char* role) const {
    if (!topic_types.count(topic))
      throw BagError(path + ": no " + role + " topic '" + topic + "' (the bag has: " + topic_list() + ")");
  }

  void load_poses(double span_s) {
    tf = std::make_unique<tf2::BufferCore>(::ros::Duration(std::max(10.0, span_s + 10.0)));
    if (!opt.pose_topic.empty()) {
      check_topic(opt.pose_topic, "pose");
      const std::string& type = topic_types.at(opt.pose_topic);
      if (!is_pose_type(type))
        throw BagError(where(opt.pose_topic) + " has type " + type +
                       ": expected nav_msgs/Odometry, geometry_msgs/PoseStamped or geometry_msgs/PoseWithCovarianceStamped");
      rosbag::View v(*bag, rosbag::TopicQuery(opt.pose_topic));
      double last = -1.0;
      for (const rosbag::MessageInstance& m : v) {
        std_msgs::Header h;
        geometry_msgs::Pose p;
        if (auto o = m.instantiate<nav_msgs::Odometry>()) {
          h = o->header;
          p = o->pose.pose;
        } else if (auto s = m.instantiate<geometry_msgs::PoseStamped>()) {
          h = s->header;
          p = s->pose;
        } else if (auto c = m.instantiate<geometry_msgs::PoseWithCovarianceStamped>()) {
          h = c->header;
          p = c->pose.pose;
        } else {
          throw BagError(where(opt.pose_topic) + " at " + stamp_text(m.getTime().toSec()) + ": a message of type " +
                         m.getDataType() + " cannot be read as a pose");
        }
        const double t = h.stamp.toSec();
        if (t < last)
          throw BagError(where(opt.pose_topic) + ": pose stamp " + stamp_text(t) + " goes back from the previous " +
                         stamp_text(last));
        last = t;
        const std::string parent = h.frame_id.empty() ? "world" : h.frame_id;
        if (pose_parent.empty()) pose_parent = parent;
        if (parent != pose_parent)
          throw BagError(where(opt.pose_topic) + " at " + stamp_text(t) + ": pose in frame '" + parent +
                         "' after poses in '" + pose_parent + "'");
        if (!tf->setTransform(pose_as_transform(h, p, parent), "pose_topic", false))
          throw BagError(where(opt.pose_topic) + " at " + stamp_text(t) + ": tf2 refused the pose (not finite, or not a unit quaternion)");
      }
      if (pose_parent.empty()) throw BagError(where(opt.pose_topic) + " holds no messages");
      return;
    }
    if (opt.fixed_frame.empty()) throw BagError(path + ": poses need a pose topic or a fixed frame for tf");
    std::vector<std::string> tf_topics;
    for (const char* t : {"/tf", "/tf_static"}) {
      const auto found = topic_types.find(t);
      if (found == topic_types.end()) continue;
      if (found->second != kTfType) throw BagError(where(t) + " has type " + found->second + ": expected " + kTfType);
      tf_topics.push_back(t);
    }
    if (tf_topics.empty()) throw BagError(path + ": no /tf or /tf_static topic for poses (the bag has: " + topic_list() + ")");
    rosbag::View v(*bag, rosbag::TopicQuery(tf_topics));
    for (const rosbag::MessageInstance& m : v) {
      auto msg = m.instantiate<tf2_msgs::TFMessage>();
      if (!msg) throw BagError(where(m.getTopic()) + " at " + stamp_text(m.getTime().toSec()) + ": not a tf2_msgs/TFMessage");
      const bool is_static = m.getTopic() == "/tf_static";
      for (const auto& t : msg->transforms)
        if (!tf->setTransform(t, m.getTopic(), is_static))
          throw BagError(where(m.getTopic()) + " at " + stamp_text(t.header.stamp.toSec()) + ": tf2 refused the transform " +
                         t.header.frame_id + " -> " + t.child_frame_id);
    }
  }

  /// T_W_S at the cloud's stamp, or nullopt if the stamp lies outside the poses.
  std::optional<tf2::Transform> pose_at(const std::string& frame, double stamp) const {
    const ::ros::Time time(stamp);
    try {
      if (!opt.pose_topic.empty()) {
        const tf2::Transform T_W_B = to_tf(tf->lookupTransform(pose_parent, kPoseFrame, time).transform);
        return opt.has_extrinsic ? T_W_B * to_tf(opt.extrinsic) : T_W_B;
      }
      if (tf->_frameExists(frame) || !opt.has_extrinsic) {
        if (frame.empty()) throw BagError(where(opt.cloud_topic) + " at " + stamp_text(stamp) + ": the cloud has no frame_id");
        return to_tf(tf->lookupTransform(opt.fixed_frame, frame, time).transform);
      }
      return to_tf(tf->lookupTransform(opt.fixed_frame, opt.base_frame, time).transform) * to_tf(opt.extrinsic);
    } catch (const tf2::ExtrapolationException&) {
      return std::nullopt;
    } catch (const tf2::TransformException& e) {
      const std::string target = opt.pose_topic.empty() ? opt.fixed_frame : pose_parent;
      const std::string source = opt.pose_topic.empty() ? (tf->_frameExists(frame) || !opt.has_extrinsic ? frame : opt.base_frame)
                                                        : std::string(kPoseFrame);
      throw BagError(where(opt.cloud_topic) + " at " + stamp_text(stamp) + ": tf cannot connect '" + source + "' to '" +
                     target + "' (" + e.what() + ")" +
                     (opt.pose_topic.empty() && !opt.has_extrinsic ? "; give --extrinsic if the cloud frame is not in tf" : ""));
    }
  }
};

BagReader::BagReader(const std::string& path, const BagReaderOptions& options) : impl_(std::make_unique<Impl>()) {
  Impl& s = *impl_;
  s.path = path;
  s.opt = options;
  if (options.cloud_topic.empty()) throw BagError(path + ": no cloud topic given");
  s.open();
  double t_min = 0.0, t_max = 0.0;
  {
    rosbag::View all(*s.bag);
    for (const rosbag::ConnectionInfo* c : all.getConnections()) s.topic_types[c->topic] = c->datatype;
    if (all.size() > 0) {
      t_min = all.getBeginTime().toSec();
      t_max = all.getEndTime().toSec();
    }
  }
  s.check_topic(options.cloud_topic, "cloud");
  if (s.topic_types.at(options.cloud_topic) != kCloudType)
    throw BagError(s.where(options.cloud_topic) + " has type " + s.topic_types.at(options.cloud_topic) + ": expected " + kCloudType);
  s.load_poses(t_max - t_min);
  s.clouds = std::make_unique<rosbag::View>(*s.bag, rosbag::TopicQuery(options.cloud_topic));
  s.count = s.clouds->size();
  s.it = s.clouds->begin();
}

BagReader::~BagReader() = default;

bool BagReader::next(io::PointCloud2* cloud, RigidTransform* T_W_S) {
  Impl& s = *impl_;
  while (s.it != s.clouds->end()) {
    const rosbag::MessageInstance& m = *s.it;
    auto msg = m.instantiate<sensor_msgs::PointCloud2>();
    ++s.it;
    ++s.read;
    if (!msg)
      throw BagError(s.where(s.opt.cloud_topic) + " at " + stamp_text(m.getTime().toSec()) + ": a message of type " +
                     m.getDataType() + " cannot be read as " + kCloudType);
    const double stamp = msg->header.stamp.toSec();
    if (stamp < s.last_stamp)
      throw BagError(s.where(s.opt.cloud_topic) + ": cloud stamp " + stamp_text(stamp) + " goes back from the previous " +
                     stamp_text(s.last_stamp));
    s.last_stamp = stamp;
    const std::optional<tf2::Transform> pose = s.pose_at(msg->header.frame_id, stamp);
    if (!pose) {
      ++s.skipped;
      continue;
    }
    *T_W_S = from_tf(*pose);
    cloud->topic = s.opt.cloud_topic;
    cloud->frame_id = msg->header.frame_id;
    cloud->stamp_s = stamp;
    cloud->height = msg->height;
    cloud->width = msg->width;
    cloud->point_step = msg->point_step;
    cloud->row_step = msg->row_step;
    cloud->is_bigendian = msg->is_bigendian != 0;
    cloud->is_dense = msg->is_dense != 0;
    cloud->fields.clear();
    for (const auto& f : msg->fields) cloud->fields.push_back({f.name, f.offset, f.datatype, f.count});
    cloud->data = std::move(msg->data);
    return true;
  }
  return false;
}

std::size_t BagReader::cloud_count() const { return impl_->count; }
std::size_t BagReader::clouds_read() const { return impl_->read; }
std::size_t BagReader::skipped_outside_poses() const { return impl_->skipped; }
bool BagReader::recovered() const { return !impl_->recovered_dir.empty(); }

std::string BagReader::describe() const {
  const Impl& s = *impl_;
  std::string d = "ROS bag " + s.path + (recovered() ? " (no index: read from a reindexed copy, complete chunks only)" : "") +
                  ": " + std::to_string(s.count) + " clouds on " + s.opt.cloud_topic + ", poses from ";
  if (!s.opt.pose_topic.empty())
    d += s.opt.pose_topic + " in '" + s.pose_parent + "'";
  else
    d += "tf in '" + s.opt.fixed_frame + "'";
  if (s.opt.has_extrinsic) d += " with an extrinsic";
  return d;
}

}  // namespace gmmx::ros
