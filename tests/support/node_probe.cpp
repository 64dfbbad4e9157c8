// A test subscriber of gmmx_node (tests/test_gmmx_node.cpp): saves every keyframe message it
// receives as OUT/keyframe_<k>.bin, counts the occupied-GMM markers and the local grid's points,
// saves every path (with a third argument "path") as OUT/path_<k>.txt (a line "stamp" and one line
// "t x y z yaw" per pose), and keeps OUT/status.txt current; OUT/ready appears once the node's topics
// are connected. Runs until SIGINT. C++17 with roscpp.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <string>

#include <nav_msgs/Path.h>
#include <ros/ros.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_msgs/UInt8MultiArray.h>
#include <visualization_msgs/MarkerArray.h>

namespace {

std::string out_dir;
std::size_t keyframes = 0, markers = 0, grid_messages = 0, grid_points = 0, paths = 0;

void write_status() {
  const std::string tmp = out_dir + "/status.tmp";
  {
    std::ofstream f(tmp);
    f << "keyframes " << keyframes << "\nmarkers " << markers << "\ngrid_messages " << grid_messages << "\ngrid_points "
      << grid_points << "\npaths " << paths << "\n";
  }
  std::rename(tmp.c_str(), (out_dir + "/status.txt").c_str());
}

void on_keyframe(const std_msgs::UInt8MultiArray::ConstPtr& m) {
  std::ofstream f(out_dir + "/keyframe_" + std::to_string(keyframes) + ".bin", std::ios::binary);
  f.write(reinterpret_cast<const char*>(m->data.data()), static_cast<std::streamsize>(m->data.size()));
  f.close();
  ++keyframes;
  write_status();
}

void on_markers(const visualization_msgs::MarkerArray::ConstPtr& m) {
  markers += m->markers.size();
  write_status();
}

void on_grid(const sensor_msgs::PointCloud2::ConstPtr& m) {
  ++grid_messages;
  grid_points = std::size_t{m->width} * m->height;
  write_status();
}

void on_path(const nav_msgs::Path::ConstPtr& m) {
  {
    std::ofstream f(out_dir + "/path_" + std::to_string(paths) + ".txt");
    f << std::setprecision(17) << m->header.stamp.toSec() << "\n";
    for (const auto& p : m->poses) {
      const auto& q = p.pose.orientation;
      const double yaw = std::atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z));
      f << (p.header.stamp - m->header.stamp).toSec() << " " << p.pose.position.x << " " << p.pose.position.y << " "
        << p.pose.position.z << " " << yaw << "\n";
    }
  }
  ++paths;
  write_status();
}

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "gmmx_node_probe");
  if (argc < 3) {
    std::fprintf(stderr, "usage: node_probe OUT_DIR NODE_NAME [path]\n");
    return 2;
  }
  out_dir = argv[1];
  const std::string node = argv[2];
  ros::NodeHandle nh;
  ros::Subscriber a = nh.subscribe(node + "/keyframes", 1000, on_keyframe);
  ros::Subscriber b = nh.subscribe(node + "/occupied_gmm", 1000, on_markers);
  ros::Subscriber c = nh.subscribe(node + "/local_grid", 100, on_grid);
  const bool with_path = argc > 3 && std::string(argv[3]) == "path";
  ros::Subscriber d;
  if (with_path) d = nh.subscribe(node + "/path", 100, on_path);
  write_status();
  bool ready = false;
  ros::Rate rate(50.0);
  while (ros::ok()) {
    ros::spinOnce();
    if (!ready && a.getNumPublishers() > 0 && b.getNumPublishers() > 0 && c.getNumPublishers() > 0 &&
        (!with_path || d.getNumPublishers() > 0)) {
      std::ofstream(out_dir + "/ready") << "ready\n";
      ready = true;
    }
    rate.sleep();
  }
  write_status();
  return 0;
}
