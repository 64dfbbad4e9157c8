// The OpenCL path under injected failures (issue "no crash, no bomb, no silent loss"): a program that
// fails to build and a device allocation that fails mid-run make the CLI fall back to the CPU with
// one warning and the same result as the CPU backend, or, in strict mode (--require-opencl), fail
// with exit status 1 and a message saying so. The failures come from tests/fault/cl_fault.cpp,
// preloaded ahead of the OpenCL ICD loader; the missing platform is
// CliRobustness.StrictOpenClModeFailsWhenTheOpenClBackendIsMissing.
#include <filesystem>
#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

/// A keyframe written by `gmmx fit`, without its wall-clock times.
nlohmann::json fitted(const std::string& path) {
  std::ifstream f(path);
  nlohmann::json j = nlohmann::json::parse(f);
  j.at("fit").erase("times_s");
  return j;
}

std::size_t count_of(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + what.size())) ++n;
  return n;
}

/// Runs the CLI on the OpenCL backend with the fault library preloaded and `faults` (VAR=value ...)
/// set. Under ASan the preloaded library comes before the sanitizer's runtime, which ASan accepts
/// once told to.
int faulty_cli(const std::string& faults, const std::string& args, std::string* out) {
  const std::string env = "LD_PRELOAD=" + std::string(GMMX_CL_FAULT_LIBRARY) + " ASAN_OPTIONS=${ASAN_OPTIONS}" +
                          ":verify_asan_link_order=0 GMMX_REQUIRE_OPENCL=0 " + faults + " ";
  out->clear();
  return test::run_command(env + GMMX_CLI + " --backend opencl " + args + " 2>&1", out);
}

class FaultInjection : public ::testing::Test {
 protected:
  void SetUp() override {
    if (rt::list_opencl_devices().empty()) GTEST_SKIP() << "no OpenCL device (PoCL provides one in CI)";
  }
  std::string dir_ = test::temp_dir("fault");
};

TEST_F(FaultInjection, AProgramThatFailsToBuildFallsBackToTheCpuOnceOrFailsWhenStrict) {
  std::string out;
  ASSERT_EQ(test::run_command(std::string(GMMX_CLI) + " --backend cpu fit --synthetic --out " + dir_ + "/cpu.json 2>&1",
                              &out),
            0)
      << out;
  ASSERT_EQ(faulty_cli("GMMX_FAULT_CL_BUILD=1", "fit --synthetic --out " + dir_ + "/fallback.json", &out), 0) << out;
  EXPECT_EQ(count_of(out, "warning:"), 1u) << out;
  EXPECT_THAT(out, HasSubstr("CPU fallback")) << out;
  // Nothing ran on the device, so the fit is the CPU backend's, bit for bit.
  EXPECT_EQ(fitted(dir_ + "/fallback.json"), fitted(dir_ + "/cpu.json"));

  EXPECT_EQ(faulty_cli("GMMX_FAULT_CL_BUILD=1", "--require-opencl fit --synthetic --out " + dir_ + "/strict.json", &out), 1)
      << out;
  EXPECT_THAT(out, HasSubstr("OpenCL backend failed")) << out;
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/strict.json"));
}

TEST_F(FaultInjection, ADeviceAllocationFailureMidRunSwitchesToTheCpuAndTheRunCompletes) {
  // The first 40 buffers are allocated: the run starts on the device (summary.json names it), the
  // 41st allocation fails inside a kernel call, which reruns on the CPU, and the rest of the run
  // stays there.
  const std::string run = dir_ + "/explore";
  std::string out;
  ASSERT_EQ(faulty_cli("GMMX_FAULT_CL_ALLOC_AFTER=40",
                       "explore --world box-room --duration 3 --no-plots --cloud-points 0 --out " + run, &out),
            0)
      << out;
  EXPECT_EQ(count_of(out, "warning:"), 1u) << out;
  EXPECT_THAT(out, HasSubstr("CL_MEM_OBJECT_ALLOCATION_FAILURE")) << out;
  EXPECT_THAT(out, HasSubstr("switching to the CPU fallback")) << out;
  std::ifstream sj(run + "/summary.json");
  const auto summary = nlohmann::json::parse(sj);
  EXPECT_EQ(summary.at("backend").get<std::string>().rfind("opencl", 0), 0u) << summary.at("backend");
  EXPECT_EQ(summary.at("collisions"), 0);
  EXPECT_EQ(summary.at("frames"), 31) << "every tick of the 3 s run was mapped";

  ASSERT_EQ(faulty_cli("GMMX_FAULT_CL_ALLOC_AFTER=40",
                       "--require-opencl explore --world box-room --duration 3 --no-plots --cloud-points 0 --out " +
                           dir_ + "/strict",
                       &out),
            1)
      << out;
  EXPECT_THAT(out, HasSubstr("OpenCL backend failed")) << out;
  EXPECT_THAT(out, HasSubstr("CL_MEM_OBJECT_ALLOCATION_FAILURE")) << out;
  EXPECT_THAT(out, Not(HasSubstr("outputs in"))) << out;
}

}  // namespace
}  // namespace gmmx
