// gmmx receive end to end: a short exploration writes its link stream (v2 keyframes) to a file and
// to a FIFO while it runs; the base station rebuilds the explorer's own map from it (every keyframe,
// every component within the quantisation of the onboard one), writes .bt, cloud and summary, and
// skips a corrupted message with a warning naming its offset.
#include <sys/stat.h>

#include <cstdio>
#include <fstream>
#include <iterator>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <octomap/octomap.h>

#include "pipeline/map/link.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

struct Recorded {
  std::string dir;
  std::vector<std::uint8_t> stream;
};

nlohmann::json read_json(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f) << path;
  nlohmann::json j;
  f >> j;
  return j;
}

std::vector<std::uint8_t> read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

const Recorded& recorded() {
  static const Recorded r = [] {
    Recorded x;
    x.dir = test::temp_dir("cmd_receive");
    const int rc = test::run_command(std::string(GMMX_CLI) + " --backend cpu --threads 2 --quiet explore --world cave --duration 12 "
                                     "--no-plots --cloud-points 0 --link-out " + x.dir + "/stream.bin --out " + x.dir + "/run > /dev/null 2>&1");
    EXPECT_EQ(rc, 0);
    x.stream = read_bytes(x.dir + "/stream.bin");
    return x;
  }();
  return r;
}

int receive(const std::string& args, std::string* out = nullptr) {
  return test::run_command(std::string(GMMX_CLI) + " --backend cpu receive " + args + " 2>&1", out);
}

/// The received map against the explorer's onboard map: same keyframes, poses exact, each component
/// within the default quantisation of an onboard one (means within half a step per axis).
void expect_same_map(const std::string& received_path, const std::string& onboard_path) {
  const auto rx = link::load_map(received_path);
  const auto onboard = link::load_map(onboard_path);
  ASSERT_EQ(rx.size(), onboard.size());
  ASSERT_GE(rx.size(), 2u);
  for (std::size_t i = 0; i < rx.size(); ++i) {
    EXPECT_EQ(rx[i].id, onboard[i].id);
    EXPECT_EQ(rx[i].T_W_S.translation(), onboard[i].T_W_S.translation());
    for (bool free : {false, true}) {
      const Gmm& a = free ? rx[i].free : rx[i].occupied;
      const Gmm& b = free ? onboard[i].free : onboard[i].occupied;
      const link::KeyframeCoding coding;
      const double half_step =
          0.5 * static_cast<double>(static_cast<float>((free ? coding.free : coding.occupied).mean_step_m)) + 1e-5;
      EXPECT_EQ(a.support, b.support);
      EXPECT_LE(a.size(), b.size());  // components with identical codes are merged
      EXPECT_GE(a.size(), b.size() * 9 / 10);
      for (const auto& c : b.components) {
        double best = 1e30;
        for (const auto& d : a.components) best = std::min(best, (d.mean_vec() - c.mean_vec()).cast<double>().lpNorm<Eigen::Infinity>());
        EXPECT_LE(best, half_step);
      }
    }
  }
}

TEST(CmdReceive, RebuildsTheExplorersMapFromItsStream) {
  const Recorded& r = recorded();
  ASSERT_FALSE(r.stream.empty());
  std::string out;
  ASSERT_EQ(receive(r.dir + "/stream.bin --out " + r.dir + "/rx --cloud-points 5000 --compare " + r.dir + "/run/map.gmmx", &out), 0)
      << out;
  expect_same_map(r.dir + "/rx/received.gmmx", r.dir + "/run/map.gmmx");
  const auto s = read_json(r.dir + "/rx/summary.json");
  const auto run_summary = read_json(r.dir + "/run/summary.json");
  EXPECT_EQ(s["keyframes"], run_summary["keyframes"]);
  EXPECT_EQ(s["bytes_received"].get<std::uint64_t>(), r.stream.size());
  EXPECT_EQ(s["bytes_received"], run_summary["bytes_sent"]);  // MCG sends keyframes only
  EXPECT_TRUE(s["errors"].empty());
  // The received (quantised) map's occupancy ranks the onboard map's reconstruction well; the AUC
  // includes resampling noise (canonical order draws other samples).
  EXPECT_GT(s["compare"]["auc"].get<double>(), 0.9);
  EXPECT_EQ(s["compare"]["keyframes"], s["keyframes"]);
  ASSERT_EQ(s["messages"].size(), 1u);
  EXPECT_EQ(s["messages"][0]["version"], 2);
  octomap::OcTree tree(0.1);
  ASSERT_TRUE(tree.readBinary(r.dir + "/rx/map.bt"));
  EXPECT_NEAR(tree.getResolution(), 0.2, 1e-9);
  std::size_t occupied = 0;
  for (auto it = tree.begin_leafs(); it != tree.end_leafs(); ++it) occupied += tree.isNodeOccupied(*it) ? 1 : 0;
  EXPECT_GT(occupied, 100u);
  struct stat st {};
  EXPECT_EQ(::stat((r.dir + "/rx/map_cloud.ply").c_str(), &st), 0);
}

TEST(CmdReceive, ReadsStdinAndSkipsACorruptMessage) {
  const Recorded& r = recorded();
  const auto spans = link::split_messages(r.stream);
  ASSERT_GE(spans.size(), 2u);
  auto bad = r.stream;
  const std::size_t offset = static_cast<std::size_t>(spans[1].data() - r.stream.data());
  bad[offset + spans[1].size() / 2] ^= 0x01;
  const std::string path = r.dir + "/bad.bin";
  {
    std::ofstream f(path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(bad.data()), static_cast<std::streamsize>(bad.size()));
  }
  std::string out;
  ASSERT_EQ(receive("- --out " + r.dir + "/rx_bad --cloud-points 0 < " + path, &out), 0) << out;
  EXPECT_NE(out.find("warning: skipped"), std::string::npos) << out;
  EXPECT_NE(out.find("bytes at offset " + std::to_string(offset) + ": link: CRC mismatch"), std::string::npos) << out;
  const auto s = read_json(r.dir + "/rx_bad/summary.json");
  EXPECT_EQ(s["keyframes"].get<std::size_t>(), spans.size() - 1);
  ASSERT_EQ(s["errors"].size(), 1u);
  EXPECT_EQ(s["errors"][0]["offset"].get<std::size_t>(), offset);
  EXPECT_EQ(s["errors"][0]["code"], "CRC mismatch");
  EXPECT_EQ(s["errors"][0]["skipped_bytes"].get<std::size_t>(), spans[1].size());
}

TEST(CmdReceive, FollowsAFifoWrittenByARunningExploration) {
  const std::string dir = test::temp_dir("cmd_receive_fifo");
  const std::string fifo = dir + "/link.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const std::string cmd = std::string(GMMX_CLI) + " --backend cpu --quiet receive " + fifo + " --out " + dir +
                          "/rx --cloud-points 0 --write-every 1 > " + dir + "/rx.log 2>&1 & " + GMMX_CLI +
                          " --backend cpu --threads 2 --quiet explore --world cave --duration 12 --no-plots --cloud-points 0 "
                          "--link-out " + fifo + " --out " + dir + "/run > /dev/null 2>&1; status=$?; wait; exit $status";
  ASSERT_EQ(test::run_command("bash -c '" + cmd + "'"), 0);
  expect_same_map(dir + "/rx/received.gmmx", dir + "/run/map.gmmx");
}

TEST(CmdReceive, BadInputIsAClearError) {
  std::string out;
  EXPECT_EQ(receive("/nonexistent/stream.bin", &out), 1);
  EXPECT_NE(out.find("cannot open /nonexistent/stream.bin"), std::string::npos) << out;
  const Recorded& r = recorded();
  EXPECT_EQ(receive(r.dir + "/stream.bin --out " + r.dir + "/rx_box --box 1,2,3", &out), 1);
  EXPECT_NE(out.find("--box"), std::string::npos) << out;
}

}  // namespace
}  // namespace gmmx
