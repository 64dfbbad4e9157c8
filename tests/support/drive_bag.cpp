#include "support/drive_bag.h"

#include <cmath>

#include "support/bag_writer.h"
#include "support/map_reference.h"

namespace gmmx::test {

ros::RigidTransform rigid(const Pose& T) {
  const Eigen::Quaterniond q(T.rotation());
  const Eigen::Vector3d t = T.translation();
  return {{t.x(), t.y(), t.z()}, {q.w(), q.x(), q.y(), q.z()}};
}

io::PointCloud2 cloud_of(const Points& p, const std::string& frame, double stamp) {
  std::vector<float> xyz(p.data(), p.data() + p.size());
  std::vector<float> intensity(static_cast<std::size_t>(p.cols()), 1.0f);
  io::PointCloud2 c = test::ros_encoded_cloud(xyz, intensity);
  c.frame_id = frame;
  c.stamp_s = stamp;
  return c;
}

Pose extrinsic() {
  Pose E = Pose::Identity();
  E.translate(Eigen::Vector3d(0.3, 0.0, 0.3));
  E.rotate(Eigen::AngleAxisd(10.0 * M_PI / 180.0, Eigen::Vector3d::UnitY()));
  return E;
}

const char* name_of(Poses p) {
  switch (p) {
    case Poses::Odometry: return "Odometry";
    case Poses::PoseStamped: return "PoseStamped";
    case Poses::PoseWithCovariance: return "PoseWithCovariance";
    case Poses::TfWithStatic: return "TfWithStatic";
    case Poses::TfBaseOnly: return "TfBaseOnly";
  }
  return "";
}

/// The cave drive as a bag: clouds on /points in frame "lidar", poses as chosen.
void write_drive_bag(const std::string& path, Poses poses, std::size_t frames, std::uint32_t chunk_bytes) {
  const test::CaveDrive& d = test::cave_drive();
  BagWriter w(path, false, chunk_bytes);
  const Pose E = extrinsic();
  if (poses == Poses::TfWithStatic) w.tf(kEpoch, "base_link", "lidar", rigid(E), true);
  const std::size_t n = frames ? frames : d.frames.size();
  for (std::size_t i = 0; i < n; ++i) {
    const Frame& f = d.frames[i];
    const double t = kEpoch + f.t;
    switch (poses) {
      case Poses::Odometry: w.pose("/odom", PoseMessage::Odometry, "map", "lidar", t, rigid(f.T_W_S)); break;
      case Poses::PoseStamped: w.pose("/pose", PoseMessage::PoseStamped, "map", "", t, rigid(f.T_W_S)); break;
      case Poses::PoseWithCovariance: w.pose("/pose", PoseMessage::PoseWithCovarianceStamped, "map", "", t, rigid(f.T_W_S)); break;
      case Poses::TfWithStatic:
      case Poses::TfBaseOnly: w.tf(t, "map", "base_link", rigid(f.T_W_S * E.inverse())); break;
    }
    w.cloud("/points", cloud_of(f.points, "lidar", t));
  }
}

std::vector<Frame> stamped_frames(std::size_t n) {
  std::vector<Frame> frames = test::cave_drive().frames;
  if (n) frames.resize(n);
  for (Frame& f : frames) f.t += kEpoch;
  return frames;
}

}  // namespace gmmx::test
