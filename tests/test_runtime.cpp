// The runtime: backend parsing, environment overrides, selection and fallback, the thread budget,
// the profiler, and embedded kernel sources.
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <stdexcept>
#include <thread>

#include <gtest/gtest.h>
#include <tbb/parallel_for.h>
#include <tbb/enumerable_thread_specific.h>

#include "runtime/kernel_sources.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

TEST(Backend, ParsesNamesAndRejectsOthers) {
  EXPECT_EQ(rt::parse_backend("auto"), rt::BackendChoice::Auto);
  EXPECT_EQ(rt::parse_backend("CPU"), rt::BackendChoice::Cpu);
  EXPECT_EQ(rt::parse_backend("opencl"), rt::BackendChoice::OpenCL);
  EXPECT_THROW(rt::parse_backend("cuda"), std::invalid_argument);
  EXPECT_THROW(rt::parse_backend(""), std::invalid_argument);
}

TEST(Backend, EnvironmentOverridesOptions) {
  ::setenv("GMMX_BACKEND", "cpu", 1);
  ::setenv("GMMX_THREADS", "3", 1);
  const auto o = rt::options_from_environment();
  EXPECT_EQ(o.backend, rt::BackendChoice::Cpu);
  EXPECT_EQ(o.threads, 3);
  ::setenv("GMMX_THREADS", "three", 1);
  EXPECT_THROW(rt::options_from_environment(), std::invalid_argument);
  ::unsetenv("GMMX_BACKEND");
  ::unsetenv("GMMX_THREADS");
}

TEST(Backend, CpuIsAlwaysAvailable) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  rt::Runtime r(o);
  EXPECT_EQ(r.backend(), rt::BackendKind::Cpu);
  EXPECT_TRUE(r.fallback_reason().empty());
}

TEST(Backend, MissingDeviceFallsBackWithReasonOrThrowsWhenStrict) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::OpenCL;
  o.device = 999;
  o.quiet = true;
  rt::Runtime r(o);
  EXPECT_EQ(r.backend(), rt::BackendKind::Cpu);
  EXPECT_NE(r.fallback_reason().find("999"), std::string::npos) << r.fallback_reason();
  o.strict = true;
  EXPECT_THROW(rt::Runtime{o}, std::runtime_error);
}

TEST(Backend, DispatchFallsBackOnDeviceError) {
  const auto devices = rt::list_opencl_devices();
  if (devices.empty()) GTEST_SKIP() << "no OpenCL device";
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::OpenCL;
  o.device = 0;
  o.quiet = true;
  rt::Runtime r(o);
  ASSERT_EQ(r.backend(), rt::BackendKind::OpenCL);
  bool cpu_ran = false;
  r.dispatch("failing", [](rt::ClContext&) { throw std::runtime_error("simulated device loss"); },
             [&](const rt::ThreadBudget&) { cpu_ran = true; });
  EXPECT_TRUE(cpu_ran);
  EXPECT_EQ(r.backend(), rt::BackendKind::Cpu);
  EXPECT_NE(r.fallback_reason().find("simulated device loss"), std::string::npos);
}

TEST(ThreadBudget, DefaultIsAtMostFourAndArenaHonoursIt) {
  EXPECT_GE(rt::ThreadBudget::default_threads(), 1);
  EXPECT_LE(rt::ThreadBudget::default_threads(), 4);
  const rt::ThreadBudget one(1);
  tbb::enumerable_thread_specific<int> seen;
  one.run([&] {
    tbb::parallel_for(0, 10000, [&](int) { seen.local() = 1; });
  });
  EXPECT_EQ(seen.size(), 1u) << "a budget of one thread ran work on several threads";
}

TEST(ThreadBudget, RunBesideRunsBothAndPropagatesErrorsAfterBothFinish) {
  for (int threads : {1, 2}) {
    const rt::ThreadBudget budget(threads);
    std::atomic<int> side{0}, main{0};
    budget.run_beside([&] { side = 1; }, [&] { main = 1; });
    EXPECT_EQ(side.load() + main.load(), 2) << threads << " threads";
    // main throws: the side task has finished when the exception arrives.
    std::atomic<bool> side_done{false};
    EXPECT_THROW(budget.run_beside(
                     [&] {
                       std::this_thread::sleep_for(std::chrono::milliseconds(20));
                       side_done = true;
                     },
                     [] { throw std::runtime_error("main"); }),
                 std::runtime_error);
    EXPECT_TRUE(side_done.load()) << threads << " threads";
    // side throws: wait() rethrows it after main.
    std::atomic<bool> main_done{false};
    EXPECT_THROW(budget.run_beside([] { throw std::logic_error("side"); }, [&] { main_done = true; }), std::logic_error);
    EXPECT_TRUE(main_done.load()) << threads << " threads";
  }
}

TEST(Profiler, ComputesCallsMeanAndP95) {
  rt::Profiler p;
  for (int i = 1; i <= 100; ++i) p.record("stage", i * 1e-3);
  const auto s = p.stats();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0].calls, 100u);
  EXPECT_NEAR(s[0].mean_s, 50.5e-3, 1e-12);
  EXPECT_NEAR(s[0].p95_s, 95e-3, 1e-12);
  EXPECT_NEAR(s[0].max_s, 100e-3, 1e-12);
  EXPECT_NE(p.table().find("stage"), std::string::npos);
}

TEST(KernelSources, EmbeddedAndIncludesResolved) {
  const std::string text = rt::expand_kernel_source("kernels/common.h");
  EXPECT_NE(text.find("GMMX_KERNELS_COMMON_H"), std::string::npos);
  EXPECT_THROW(rt::expand_kernel_source("kernels/nope.cl"), std::runtime_error);
}

}  // namespace
}  // namespace gmmx
