#pragma once
// Test helpers shared by every suite: backend parameterisation over the devices present, paths to
// the real data in ../shared/data (skipped with a message when absent), running the CLI, and the
// check of a decoder's FormatError.

#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "pipeline/io/input_limits.h"
#include "runtime/runtime.h"

namespace gmmx::test {

/// One backend a kernel test runs on: "cpu", and "opencl<N>" for every OpenCL device found.
struct BackendCase {
  std::string name;
  rt::RuntimeOptions options;  ///< strict: an OpenCL failure fails the test instead of falling back
};

/// The CPU plus every OpenCL device present (PoCL on a CPU-only machine). If GMMX_REQUIRE_OPENCL=1
/// is set (CI does) and no OpenCL device is found, this aborts: the OpenCL path must be exercised.
std::vector<BackendCase> backend_cases();

/// For INSTANTIATE_TEST_SUITE_P(..., ::testing::ValuesIn(backend_cases()), backend_case_name).
std::string backend_case_name(const ::testing::TestParamInfo<BackendCase>& info);

inline void PrintTo(const BackendCase& c, std::ostream* os) { *os << c.name; }

/// The CPU backend with a thread budget of `threads` (for tests that compare thread counts).
rt::RuntimeOptions cpu_options(int threads);

/// Absolute path of ../shared/data/<relative> if it exists, else nullopt.
std::optional<std::string> shared_data(const std::string& relative);

/// Path of the project source tree.
std::string source_dir();

/// Runs a shell command, returns its exit status and (if out given) its stdout.
int run_command(const std::string& command, std::string* out = nullptr);

/// A fresh, empty temporary directory, removed at process exit.
std::string temp_dir(const std::string& tag);

/// Expects `what` to throw io::FormatError whose message names `file` and contains `needle`.
template <class F>
void expect_format_error(F&& what, const std::string& file, const std::string& needle) {
  try {
    what();
    ADD_FAILURE() << "no FormatError for " << file << " (expected '" << needle << "')";
  } catch (const io::FormatError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(file), std::string::npos) << msg;
    EXPECT_NE(msg.find(needle), std::string::npos) << msg;
  }
}

}  // namespace gmmx::test

/// Skips the current test with a clear message when ../shared/data/<rel> is absent; otherwise
/// declares `var` as its absolute path.
#define GMMX_SHARED_DATA_OR_SKIP(var, rel)                                                  \
  const auto var##_opt = ::gmmx::test::shared_data(rel);                                    \
  if (!var##_opt) GTEST_SKIP() << "../shared/data/" << (rel) << " is absent; skipping test"; \
  const std::string var = *var##_opt
