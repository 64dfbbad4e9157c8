// gmmx_node with Debian's real roscore: the test starts roscore on a free port (its own ROS_HOME and
// log directory), the node and a test subscriber (support/node_probe.cpp), plays a bag of the cave
// drive written with rosbag's writer (tf with tf_static) through `rosbag play`, and checks what the
// node publishes (each keyframe's link message, one ellipsoid marker per occupied component, the
// local grid's occupied cells) and saves (the ~save_map service and the shutdown hook) against the
// onboard module fed the same frames. Every wait is bounded and every process is stopped, also when
// a check fails. Skipped when gmmx_node was not built (no libroscpp-dev).
#include <gtest/gtest.h>

#if defined(GMMX_NODE) && defined(GMMX_HAVE_ROSBAG)

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <thread>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"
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
  const std::vector<Keyframe> expected = test::onboard_keyframes(test::stamped_frames(kFrames), onboard::OnboardConfig{}, 2);
  ASSERT_GE(expected.size(), 1u);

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

  const std::string saved = dir + "/saved.gmmx";
  Child node({GMMX_NODE, "cloud_in:=/points", "_frame_id:=map", "_save_path:=" + saved, "_queue_size:=100", "_backend:=cpu",
              "_threads:=2"},
             dir + "/node.log");
  Child probe({GMMX_NODE_PROBE, dir + "/probe", "/gmmx_node"}, dir + "/probe.log");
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
  roscore.stop(20.0);
}

}  // namespace
}  // namespace gmmx

#else

TEST(GmmxNode, PublishesAndSavesTheKeyframesOfAPlayedBag) {
  GTEST_SKIP() << "skipped: gmmx_node was not built (libroscpp-dev or librosbag-dev absent; tools/setup installs them)";
}

#endif
