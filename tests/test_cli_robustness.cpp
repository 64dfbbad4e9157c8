// The gmmx command line under hostile input (issue "no crash, no bomb, no silent loss"): every bad
// value is refused with exit status 1 and a message naming the option, no value that overflows is
// written out, a failed write is an error naming the file, and the strict OpenCL mode fails when
// the OpenCL backend it asks for is missing.
#include <filesystem>
#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "support/test_support.h"

namespace gmmx {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

int gmmx_cli(const std::string& args, std::string* out) {
  out->clear();
  return test::run_command(std::string(GMMX_CLI) + " --backend cpu " + args + " 2>&1", out);
}

std::string dir() {
  static const std::string d = test::temp_dir("cli_robustness");
  return d;
}

/// A one-keyframe map of the synthetic scan, written by the CLI itself.
const std::string& synthetic_map() {
  static const std::string path = [] {
    const std::string p = dir() + "/room.gmmx";
    std::string out;
    EXPECT_EQ(gmmx_cli("fit --synthetic --out " + p, &out), 0) << out;
    return p;
  }();
  return path;
}

TEST(CliRobustness, SimRefusesAPoseFarOutsideFloatRayTracingRange) {
  // Above about 1.84e18 Embree's ray.valid() assertion aborted the process.
  std::string out;
  EXPECT_EQ(gmmx_cli("sim --world box-room --pose 1.9e18,0,0,0 --out " + dir() + "/far.pcd", &out), 1) << out;
  EXPECT_THAT(out, HasSubstr("--pose"));
  EXPECT_THAT(out, HasSubstr("1e+07"));  // the documented coordinate limit
  EXPECT_FALSE(std::filesystem::exists(dir() + "/far.pcd"));
}

TEST(CliRobustness, SimRefusesNoiseThatWouldWriteInfiniteCoordinates) {
  std::string out;
  EXPECT_EQ(gmmx_cli("sim --world box-room --noise 1e30 --out " + dir() + "/noisy.pcd", &out), 1) << out;
  EXPECT_THAT(out, HasSubstr("range_noise_std_m"));
}

TEST(CliRobustness, SimRefusesAScanTooLargeToAllocateWithAClearMessage) {
  std::string out;
  EXPECT_EQ(gmmx_cli("sim --world box-room --beams 4096 --azimuth-samples 1048576 --out " + dir() + "/big.pcd", &out), 1)
      << out;
  EXPECT_THAT(out, Not(HasSubstr("bad_alloc")));
  EXPECT_THAT(out, HasSubstr("rays"));
}

TEST(CliRobustness, FitRefusesAPoseWhoseMeansWouldNotBeFinite) {
  // 1e300 m passed the parser and gave 200 `null` means in the JSON that nothing could read back.
  std::string out;
  const std::string path = dir() + "/far.json";
  EXPECT_EQ(gmmx_cli("fit --synthetic --pose 1e300,0,0,1,0,0,0 --out " + path, &out), 1) << out;
  EXPECT_THAT(out, HasSubstr("--pose"));
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(CliRobustness, FitNormalisesAHugeQuaternionInsteadOfTurningItIntoTheIdentity) {
  // (1e154, 1e154, 0, 0) overflowed its norm to inf, normalised to 0 and became the identity; it
  // is a rotation of 90 degrees about x: (w, x) = (1, 1) / sqrt(2).
  std::string out;
  const std::string path = dir() + "/rot.json";
  ASSERT_EQ(gmmx_cli("fit --synthetic --pose 0,0,0,1e154,1e154,0,0 --out " + path, &out), 0) << out;
  std::ifstream f(path);
  const auto j = nlohmann::json::parse(f);
  const auto q = j["T_W_S"]["quaternion_wxyz"];
  EXPECT_NEAR(q[0].get<double>(), std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(q[1].get<double>(), std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(q[2].get<double>(), 0.0, 1e-12);
  EXPECT_NEAR(q[3].get<double>(), 0.0, 1e-12);
}

TEST(CliRobustness, ReconstructSizesTheGridByTheBoxNotByTheDefaultGrid) {
  // 1 M cells at 0.01 m; the refusal said "more than 2^31 - 1 cells" of the unused 20 x 20 x 12 m
  // default grid.
  std::string out;
  EXPECT_EQ(gmmx_cli("reconstruct " + synthetic_map() + " --box 0,0,0,1,1,1 --resolution 0.01 --out " + dir() +
                         "/fine.bt",
                     &out),
            0)
      << out;
  EXPECT_THAT(out, HasSubstr("at 0.010 m"));  // 100 or 101 cells a side (covering() rounds 1 / 0.01f up)
}

TEST(CliRobustness, ReconstructReportsAFailedOctomapWriteNamingTheFile) {
  // OctoMap's write() returns true when the stream fails: a full disk printed "wrote" and exit 0.
  const std::string link = dir() + "/full.ot";
  std::filesystem::remove(link);
  std::filesystem::create_symlink("/dev/full", link);
  std::string out;
  EXPECT_EQ(gmmx_cli("reconstruct " + synthetic_map() + " --box -1,-1,-1,1,1,1 --out " + link, &out), 1) << out;
  EXPECT_THAT(out, HasSubstr(link));
  EXPECT_THAT(out, Not(HasSubstr("wrote")));
}

TEST(CliRobustness, EveryWriterReportsAFullDisk) {
  for (const std::string ext : {".json", ".gmmx"}) {
    const std::string link = dir() + "/full-fit" + ext;
    std::filesystem::remove(link);
    std::filesystem::create_symlink("/dev/full", link);
    std::string out;
    EXPECT_EQ(gmmx_cli("fit --synthetic --out " + link, &out), 1) << ext << ": " << out;
    EXPECT_THAT(out, HasSubstr(link));
  }
  for (const std::string ext : {".pcd", ".ply", ".xyz", ".bin", ".pcd.bz2"}) {
    const std::string link = dir() + "/full-sim" + ext;
    std::filesystem::remove(link);
    std::filesystem::create_symlink("/dev/full", link);
    std::string out;
    EXPECT_EQ(gmmx_cli("sim --world box-room --out " + link, &out), 1) << ext << ": " << out;
    EXPECT_THAT(out, HasSubstr(link));
  }
}

TEST(CliRobustness, ExploreReportsEveryFailedWriteOfItsRunFiles) {
  // The CSVs, the ledger and the profile were written unchecked: a full disk gave a run that
  // printed its outputs and exited 0.
  for (const std::string name : {"trajectory.csv", "metrics.csv", "plans.csv", "ledger.csv", "profile.txt", "summary.json"}) {
    const std::string out_dir = test::temp_dir("cli_explore_full");
    std::filesystem::create_symlink("/dev/full", std::filesystem::path(out_dir) / name);
    std::string out;
    EXPECT_EQ(gmmx_cli("explore --world box-room --duration 1 --no-plots --cloud-points 0 --out " + out_dir, &out), 1)
        << name << ": " << out;
    EXPECT_THAT(out, HasSubstr("cannot write " + out_dir + "/" + name + ": No space left on device")) << out;
    EXPECT_THAT(out, Not(HasSubstr("outputs in"))) << out;
  }
}

TEST(CliRobustness, ExploreRefusesAStartInsideASolid) {
  // box-room's pillar: the run used to start inside it and hover.
  std::string out;
  const std::string out_dir = dir() + "/pillar";
  EXPECT_EQ(gmmx_cli("explore --world box-room --start-pose 6,4,1.5,0 --duration 1 --no-plots --out " + out_dir, &out), 1)
      << out;
  EXPECT_THAT(out, HasSubstr("inside a solid or outside the world"));
  EXPECT_FALSE(std::filesystem::exists(out_dir + "/trajectory.csv"));
}

TEST(CliRobustness, AnUnknownCommandIsAnErrorEvenWithHelp) {
  std::string out;
  EXPECT_NE(gmmx_cli("no-such-command --help", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("no-such-command"));
}

TEST(CliRobustness, RangeErrorsDoNotPrintThreeHundredDigits) {
  std::string out;
  EXPECT_NE(gmmx_cli("fit --synthetic --rmax -1", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("--rmax"));
  EXPECT_THAT(out, Not(HasSubstr("17976931348623157")));
  EXPECT_LT(out.size(), 400u) << out;
}

TEST(CliRobustness, ThreadsFromTheEnvironmentObeyTheLimitOfTheOption) {
  std::string out;
  EXPECT_EQ(test::run_command("GMMX_THREADS=1048576 " + std::string(GMMX_CLI) + " --backend cpu fit --synthetic 2>&1", &out),
            1)
      << out;
  EXPECT_THAT(out, HasSubstr("GMMX_THREADS"));
  EXPECT_THAT(out, HasSubstr("1024"));
}

TEST(CliRobustness, StrictOpenClModeFailsWhenTheOpenClBackendIsMissing) {
  // OCL_ICD_VENDORS pointing at an empty directory hides every OpenCL platform from the ICD loader.
  const std::string empty = dir() + "/no-icd";
  std::filesystem::create_directories(empty);
  const std::string env = "OCL_ICD_VENDORS=" + empty + " ";
  std::string out;
  EXPECT_EQ(test::run_command(env + GMMX_CLI + " --backend opencl --require-opencl fit --synthetic 2>&1", &out), 1)
      << out;
  EXPECT_THAT(out, HasSubstr("OpenCL"));
  EXPECT_THAT(out, Not(HasSubstr("switching to")));
  EXPECT_EQ(test::run_command(env + "GMMX_REQUIRE_OPENCL=1 " + GMMX_CLI + " --backend opencl fit --synthetic 2>&1", &out), 1)
      << out;
  EXPECT_THAT(out, HasSubstr("OpenCL"));
  // Without the strict mode the same run falls back to the CPU with one warning and succeeds.
  EXPECT_EQ(test::run_command(env + "GMMX_REQUIRE_OPENCL=0 " + GMMX_CLI + " --backend opencl fit --synthetic 2>&1", &out), 0)
      << out;
  EXPECT_THAT(out, HasSubstr("warning"));
}

}  // namespace
}  // namespace gmmx
