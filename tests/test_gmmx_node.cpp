// gmmx_node with Debian's real roscore: the test starts roscore on a free port (its own ROS_HOME and
// log directory), the node through its launch file with the planner on (roslaunch, the package on
// ROS_PACKAGE_PATH) and a test subscriber (support/node_probe.cpp), plays a bag of the cave drive
// written with rosbag's writer (tf with tf_static) through `rosbag play`, and checks what the node
// publishes (each keyframe's link message, one ellipsoid marker per occupied component, the local
// grid's occupied cells, the planned paths) and saves (the ~save_map service and the shutdown hook)
// against the onboard module fed the same frames and planning from the same poses. Every wait is
// bounded and every process is stopped, also when a check fails. Skipped when gmmx_node was not
// built (no libroscpp-dev).
#include <gtest/gtest.h>

#if defined(GMMX_NODE) && defined(GMMX_HAVE_ROSBAG)

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <thread>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"
#include "pipeline/onboard/onboard.h"
#include "runtime/runtime.h"
#include "support/drive_bag.h"
#include "support/map_reference.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

/// Frames of the cave drive played to the node (about 4 s of recording).
constexpr std::size_t kFrames = 15;

/// A child process in its own process group (roscore starts rosmaster and rosout), stopped with
/// SIGINT, then SIGKILL, when it goes out of scope.
class Child {
 public:
  Child(std::vector<std::string> argv, const std::string& log) {
    std::vector<char*> cargs;
    for (auto& a : argv) cargs.push_back(a.data());
    cargs.push_back(nullptr);
    const char* log_path = log.c_str();
    pid_ = ::fork();
    if (pid_ == 0) {
      ::setpgid(0, 0);
      // Only async-signal-safe calls between fork and exec (the test runs threads).
      const int f = ::open(log_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (f >= 0) {
        ::dup2(f, 1);
        ::dup2(f, 2);
      }
      ::execvp(cargs[0], cargs.data());
      ::_exit(127);
    }
    if (pid_ > 0) ::setpgid(pid_, pid_);
  }
  ~Child() { stop(5.0); }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  bool started() const { return pid_ > 0; }
  bool running() {
    if (pid_ <= 0 || exited_) return false;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      exited_ = true;
      status_ = status;
    }
    return !exited_;
  }
  /// SIGINT to the group, up to timeout_s for it to exit, then SIGKILL. Returns the exit status
  /// (-1 if it had to be killed or did not exit normally).
  int stop(double timeout_s) {
    if (pid_ <= 0) return -1;
    if (running()) {
      ::kill(-pid_, SIGINT);
      const auto end = Clock::now() + std::chrono::duration<double>(timeout_s);
      while (running() && Clock::now() < end) std::this_thread::sleep_for(std::chrono::milliseconds(50));
      if (running()) {
        ::kill(-pid_, SIGKILL);
        ::waitpid(pid_, &status_, 0);
        exited_ = true;
        killed_ = true;
      }
    }
    ::kill(-pid_, SIGKILL);  // what the group left behind (roscore's children)
    pid_ = -1;
    return killed_ || !WIFEXITED(status_) ? -1 : WEXITSTATUS(status_);
  }

 private:
  pid_t pid_ = -1;
  bool exited_ = false, killed_ = false;
  int status_ = 0;
};

int free_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  int port = -1;
  if (::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 && ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len) == 0)
    port = ntohs(a.sin_port);
  ::close(s);
  return port;
}

/// Polls until pred() or timeout_s; returns pred()'s last value.
bool wait_for(double timeout_s, const std::function<bool()>& pred) {
  const auto end = Clock::now() + std::chrono::duration<double>(timeout_s);
  while (Clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return pred();
}

std::map<std::string, std::size_t> read_status(const std::string& path) {
  std::map<std::string, std::size_t> s;
  std::ifstream f(path);
  std::string k;
  std::size_t v = 0;
  while (f >> k >> v) s[k] = v;
  return s;
}

/// A path as the probe saved it: the stamp, then per pose t x y z yaw.
struct SavedPath {
  double stamp = 0.0;
  std::vector<std::array<double, 5>> poses;
};

SavedPath read_path(const std::string& file) {
  SavedPath p;
  std::ifstream f(file);
  f >> p.stamp;
  std::array<double, 5> q{};
  while (f >> q[0] >> q[1] >> q[2] >> q[3] >> q[4]) p.poses.push_back(q);
  return p;
}

/// The exploration bounds given to the node: the drive's positions and 15 m around them, in whole
/// metres (so that the launch arguments carry them exactly).
Box drive_bounds(const std::vector<Frame>& frames) {
  Eigen::Vector3d lo = frames.front().T_W_S.translation(), hi = lo;
  for (const Frame& f : frames) {
    lo = lo.cwiseMin(f.T_W_S.translation());
    hi = hi.cwiseMax(f.T_W_S.translation());
  }
  return Box{(lo.array() - 15.0).floor().matrix().cast<float>(), (hi.array() + 15.0).ceil().matrix().cast<float>()};
}

/// What the node must plan: the onboard module fed the frames, a round from the vehicle at rest at
/// each frame's pose once a second of stamps has passed (the first frame plans).
std::vector<std::pair<double, planner::MotionPrimitive>> reference_plans(const std::vector<Frame>& frames,
                                                                          const Box& bounds) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = 2;
  o.quiet = true;
  rt::Runtime runtime(o);
  onboard::OnboardConfig c;
  c.bounds = bounds;
  onboard::Onboard robot(runtime, c, frames.front().T_W_S.translation());
  std::vector<std::pair<double, planner::MotionPrimitive>> out;
  for (const Frame& f : frames) {
    robot.insert(f);
    if (!out.empty() && f.t - out.back().first < 1.0) continue;
    const Eigen::Matrix3d R = f.T_W_S.rotation();
    const auto start = planner::State::hover(f.T_W_S.translation(), std::atan2(R(1, 0), R(0, 0)));
    out.emplace_back(f.t, robot.plan(start).trajectory);
  }
  return out;
}

std::string slurp(const std::string& path) {
  try {
    return io::read_file_bytes(path);
  } catch (const io::FormatError& e) {
    return e.what();
  }
}

TEST(GmmxNode, PublishesAndSavesTheKeyframesOfAPlayedBag) {
  for (const char* tool : {"/usr/bin/roscore", "/usr/bin/rosbag", "/usr/bin/rosservice"})
    if (!fs::exists(tool)) GTEST_SKIP() << tool << " is absent (tools/setup installs python3-roslaunch, python3-rosbag, python3-rosservice)";
  const std::string dir = test::temp_dir("gmmx_node");
  const std::string bag = dir + "/drive.bag";
  test::write_drive_bag(bag, test::Poses::TfWithStatic, kFrames);
  const std::vector<Frame> frames = test::stamped_frames(kFrames);
  const std::vector<Keyframe> expected = test::onboard_keyframes(frames, onboard::OnboardConfig{}, 2);
  ASSERT_GE(expected.size(), 1u);
  const Box bounds = drive_bounds(frames);
  const auto plans = reference_plans(frames, bounds);
  ASSERT_GE(plans.size(), 2u);

  const int port = free_port();
  ASSERT_GT(port, 0);
  fs::create_directories(dir + "/ros_home");
  fs::create_directories(dir + "/probe");
  ::setenv("ROS_MASTER_URI", ("http://127.0.0.1:" + std::to_string(port)).c_str(), 1);
  ::setenv("ROS_HOME", (dir + "/ros_home").c_str(), 1);
  ::setenv("ROS_LOG_DIR", (dir + "/ros_home/log").c_str(), 1);
  ::setenv("ROS_HOSTNAME", "127.0.0.1", 1);

  Child roscore({"roscore", "-p", std::to_string(port)}, dir + "/roscore.log");
  ASSERT_TRUE(roscore.started());
  ASSERT_TRUE(wait_for(30.0, [] { return test::run_command("timeout 5 rostopic list > /dev/null 2>&1") == 0; }))
      << "roscore did not come up on port " << port << ":\n" << slurp(dir + "/roscore.log");

  // The launch file as a user runs it: the package (its package.xml and the node) on ROS_PACKAGE_PATH.
  const std::string pkg = dir + "/packages/gmmx";
  fs::create_directories(pkg);
  fs::copy_file(std::string(GMMX_SOURCE_DIR) + "/tools/gmmx_node/package.xml", pkg + "/package.xml");
  fs::create_symlink(GMMX_NODE, pkg + "/gmmx_node");
  ::setenv("ROS_PACKAGE_PATH", (dir + "/packages").c_str(), 1);
  const std::string saved = dir + "/saved.gmmx";
  std::vector<std::string> launch = {"roslaunch", std::string(GMMX_SOURCE_DIR) + "/tools/gmmx_node/gmmx_node.launch",
                                     "cloud_in:=/points", "frame_id:=map", "save_path:=" + saved, "queue_size:=100",
                                     "backend:=cpu", "threads:=2", "planner:=true"};
  const char* axes[] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) {
    launch.push_back(std::string("bounds_min_") + axes[a] + ":=" + std::to_string(bounds.min[a]));
    launch.push_back(std::string("bounds_max_") + axes[a] + ":=" + std::to_string(bounds.max[a]));
  }
  Child node(launch, dir + "/node.log");
  Child probe({GMMX_NODE_PROBE, dir + "/probe", "/gmmx_node", "path"}, dir + "/probe.log");
  ASSERT_TRUE(wait_for(30.0, [&] { return fs::exists(dir + "/probe/ready"); }))
      << "the node's topics did not connect:\n" << slurp(dir + "/node.log") << slurp(dir + "/probe.log");

  // -d 1: one second after advertising before publishing, so the node's subscriptions connect.
  ASSERT_EQ(test::run_command("timeout 60 rosbag play -q -d 1 " + bag + " > " + dir + "/play.log 2>&1"), 0) << slurp(dir + "/play.log");
  const std::string status = dir + "/probe/status.txt";
  EXPECT_TRUE(wait_for(30.0, [&] { return read_status(status)["keyframes"] >= expected.size(); }))
      << "keyframes received: " << read_status(status)["keyframes"] << " of " << expected.size() << "\n" << slurp(dir + "/node.log");

  // ~save_map, then the shutdown hook.
  EXPECT_EQ(test::run_command("timeout 20 rosservice call /gmmx_node/save_map > " + dir + "/service.log 2>&1"), 0)
      << slurp(dir + "/service.log");
  ASSERT_TRUE(fs::exists(saved)) << slurp(dir + "/node.log");
  test::expect_close_keyframes(expected, link::load_map(saved));
  fs::remove(saved);
  EXPECT_EQ(node.stop(20.0), 0) << slurp(dir + "/node.log");
  ASSERT_TRUE(fs::exists(saved)) << "the shutdown hook saved nothing:\n" << slurp(dir + "/node.log");
  test::expect_close_keyframes(expected, link::load_map(saved));

  probe.stop(10.0);
  const auto st = read_status(status);
  // Keyframe messages as published: the link's bytes, decoded.
  std::vector<Keyframe> received;
  for (std::size_t k = 0; k < st.at("keyframes"); ++k) {
    const std::string bytes = io::read_file_bytes(dir + "/probe/keyframe_" + std::to_string(k) + ".bin");
    received.push_back(link::decode_keyframe(std::span(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size())));
  }
  test::expect_close_keyframes(expected, received);
  std::size_t components = 0;
  for (const Keyframe& kf : expected) components += kf.occupied.size();
  EXPECT_EQ(st.at("markers"), components);
  EXPECT_EQ(st.at("grid_messages"), kFrames);
  EXPECT_GT(st.at("grid_points"), 100u);
  // The planned paths: one per planning round, each the reference's chosen primitive sampled from
  // t = 0 (the frame's pose) to its end at most 0.1 s apart.
  ASSERT_EQ(st.at("paths"), plans.size());
  for (std::size_t k = 0; k < plans.size(); ++k) {
    const SavedPath p = read_path(dir + "/probe/path_" + std::to_string(k) + ".txt");
    const auto& [t, trajectory] = plans[k];
    EXPECT_NEAR(p.stamp, t, test::kStampTolerance) << "path " << k;
    ASSERT_GE(p.poses.size(), 2u) << "path " << k;
    EXPECT_NEAR(p.poses.front()[0], 0.0, 1e-6);
    EXPECT_NEAR(p.poses.back()[0], trajectory.duration_s(), 1e-6) << "path " << k;
    for (std::size_t i = 0; i < p.poses.size(); ++i) {
      const auto& q = p.poses[i];
      if (i > 0) {
        EXPECT_LE(q[0] - p.poses[i - 1][0], 0.1 + 1e-6);
      }
      const planner::State s = trajectory.at(q[0]);
      EXPECT_LT((Eigen::Vector3d(q[1], q[2], q[3]) - s.position).norm(), 1e-3) << "path " << k << " pose " << i;
      EXPECT_NEAR(std::remainder(q[4] - s.yaw, 2.0 * M_PI), 0.0, 1e-3) << "path " << k << " pose " << i;
    }
  }
  roscore.stop(20.0);
}

}  // namespace
}  // namespace gmmx

#else

TEST(GmmxNode, PublishesAndSavesTheKeyframesOfAPlayedBag) {
  GTEST_SKIP() << "skipped: gmmx_node was not built (libroscpp-dev or librosbag-dev absent; tools/setup installs them)";
}

#endif
