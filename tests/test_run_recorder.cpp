// The files of an exploration run (pipeline/explore/run_recorder.h): every row written reaches its
// file, and a write that fails (a full disk, a file size limit, a directory that cannot be made) is
// an error naming the file and errno's reason, never a run that ends as a success with lost rows.
#include <sys/resource.h>

#include <cerrno>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "pipeline/explore/run_recorder.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

using ::testing::HasSubstr;

std::vector<std::string> lines_of(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(f, line);) lines.push_back(line);
  return lines;
}

/// The message of what `f` throws as std::runtime_error ("" if it throws nothing).
template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

/// A fresh directory in which `name` is a link to /dev/full: opening it works, every write fails
/// with ENOSPC, as on a full disk (and unlike a read-only directory, also for root, who runs CI).
std::string dir_with_full(const std::string& tag, const std::string& name) {
  const std::string dir = test::temp_dir(tag);
  std::filesystem::create_symlink("/dev/full", std::filesystem::path(dir) / name);
  return dir;
}

TEST(RunRecorder, EveryRowReachesItsFile) {
  const std::string dir = test::temp_dir("recorder_rows");
  RunRecorder rec(dir);
  for (int i = 0; i < 2500; ++i) rec.trajectory({0.1 * i, 1.0 + i, 2.0, 3.0, 0.5, 0.25, 0.0, 0.0, 1.5});
  for (int i = 0; i < 7; ++i) {
    PlanSample p;
    p.t = i;
    p.candidates = 67;
    rec.plan(p);
  }
  MetricsSample m;
  m.t = 249.9;
  m.bytes_sent = 123456789;
  rec.metrics(m);
  RunSummary s;
  s.mode = "mcg";
  s.collisions = 2;
  rec.summary(s);

  const auto traj = lines_of(dir + "/trajectory.csv");
  ASSERT_EQ(traj.size(), 2501u);
  EXPECT_EQ(traj.front().rfind("t,x,y,z,yaw", 0), 0u);
  EXPECT_EQ(traj.back().rfind("249.9,2500,2,3,0.5,", 0), 0u) << traj.back();
  EXPECT_EQ(lines_of(dir + "/plans.csv").size(), 8u);
  const auto met = lines_of(dir + "/metrics.csv");
  ASSERT_EQ(met.size(), 2u);
  EXPECT_EQ(met[1].rfind("249.9,0,0,123456789,", 0), 0u) << met[1];
  std::ifstream sj(dir + "/summary.json");
  const auto j = nlohmann::json::parse(sj);
  EXPECT_EQ(j.at("mode"), "mcg");
  EXPECT_EQ(j.at("collisions"), 2);

  rec.write_file("ledger.csv", "second,method,bytes,cumulative_bytes\n0,gmm,10,10\n");
  EXPECT_EQ(lines_of(dir + "/ledger.csv"), (std::vector<std::string>{"second,method,bytes,cumulative_bytes", "0,gmm,10,10"}));
}

TEST(RunRecorder, AFullDiskIsAnErrorNamingTheFileAndTheReason) {
  for (const std::string name : {"trajectory.csv", "metrics.csv", "plans.csv"}) {
    const std::string dir = dir_with_full("recorder_full", name);
    const std::string what = error_of([&] { RunRecorder rec(dir); });
    EXPECT_THAT(what, HasSubstr(dir + "/" + name)) << what;
    EXPECT_THAT(what, HasSubstr(std::strerror(ENOSPC))) << what;
  }
  for (const std::string name : {"summary.json", "ledger.csv", "profile.txt"}) {
    const std::string dir = dir_with_full("recorder_full", name);
    RunRecorder rec(dir);
    const std::string what = error_of([&] {
      if (name == "summary.json")
        rec.summary(RunSummary{});
      else
        rec.write_file(name, std::string(100, 'x'));
    });
    EXPECT_THAT(what, HasSubstr(dir + "/" + name)) << what;
    EXPECT_THAT(what, HasSubstr(std::strerror(ENOSPC))) << what;
  }
}

/// Lowers the process's file size limit (RLIMIT_FSIZE, which binds root too) for its lifetime;
/// writes past it fail with EFBIG instead of raising SIGXFSZ.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    getrlimit(RLIMIT_FSIZE, &saved_);
    old_handler_ = std::signal(SIGXFSZ, SIG_IGN);
    rlimit lower = saved_;
    lower.rlim_cur = bytes;
    ok_ = setrlimit(RLIMIT_FSIZE, &lower) == 0;
  }
  ~FileSizeLimit() {
    setrlimit(RLIMIT_FSIZE, &saved_);
    std::signal(SIGXFSZ, old_handler_);
  }
  FileSizeLimit(const FileSizeLimit&) = delete;
  FileSizeLimit& operator=(const FileSizeLimit&) = delete;
  bool ok() const { return ok_; }

 private:
  rlimit saved_{};
  void (*old_handler_)(int) = SIG_DFL;
  bool ok_ = false;
};

TEST(RunRecorder, AWriteThatFailsMidRunStopsTheRunAtOnce) {
  // The disk fills while the run goes: the rows written so far reach the file, and the first row
  // that cannot be written (at the latest when the stream's buffer is next flushed to the file)
  // throws instead of being dropped.
  const std::string dir = test::temp_dir("recorder_fsize");
  constexpr rlim_t kLimit = 64 * 1024;
  constexpr std::size_t kMaxBuffered = 64 * 1024;  // far above libstdc++'s filebuf buffer (8 KiB)
  std::string what;
  std::size_t rows = 0;
  std::size_t row_bytes = 0;
  {
    FileSizeLimit limit(kLimit);
    ASSERT_TRUE(limit.ok());
    RunRecorder rec(dir);
    what = error_of([&] {
      for (; rows < 100000; ++rows) {
        const TrajectorySample s{0.1 * static_cast<double>(rows), 123.456789, -45.678901, 1.5, 0.25, 1.0, 0.0, 0.0, 2.0};
        std::ostringstream row;
        row.precision(10);
        row << s.t << ',' << s.x << ',' << s.y << ',' << s.z << ',' << s.yaw << ',' << s.vx << ',' << s.vy << ','
            << s.vz << ',' << s.clearance_m << '\n';
        row_bytes += row.str().size();
        rec.trajectory(s);
      }
    });
  }
  EXPECT_THAT(what, HasSubstr(dir + "/trajectory.csv")) << what;
  EXPECT_THAT(what, HasSubstr(std::strerror(EFBIG))) << what;
  EXPECT_LE(row_bytes, kLimit + kMaxBuffered) << "the failure was reported late, after " << rows << " rows";
  // What did reach the file is whole rows up to the limit's cut, in order.
  EXPECT_EQ(std::filesystem::file_size(dir + "/trajectory.csv"), kLimit);
  const auto traj = lines_of(dir + "/trajectory.csv");
  ASSERT_GT(traj.size(), 100u);
  EXPECT_EQ(traj[100].rfind("9.9,123.456789,", 0), 0u) << traj[100];
}

TEST(RunRecorder, AnOutputDirectoryThatCannotBeMadeIsAnError) {
  // A path through a regular file cannot be a directory, whoever runs the test.
  const std::string dir = test::temp_dir("recorder_dir");
  std::ofstream(dir + "/file") << "x";
  const std::string what = error_of([&] { RunRecorder rec(dir + "/file/run"); });
  EXPECT_THAT(what, HasSubstr("cannot create output directory " + dir + "/file/run")) << what;
}

}  // namespace
}  // namespace gmmx
