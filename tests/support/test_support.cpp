#include "support/test_support.h"

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <sys/wait.h>
#include <unistd.h>

namespace gmmx::test {

std::vector<BackendCase> backend_cases() {
  std::vector<BackendCase> cases;
  rt::RuntimeOptions cpu;
  cpu.backend = rt::BackendChoice::Cpu;
  cases.push_back({"cpu", cpu});
  std::string error;
  for (const auto& d : rt::list_opencl_devices(&error)) {
    rt::RuntimeOptions o;
    o.backend = rt::BackendChoice::OpenCL;
    o.device = d.index;
    o.strict = true;
    cases.push_back({"opencl" + std::to_string(d.index), o});
  }
  const char* require = std::getenv("GMMX_REQUIRE_OPENCL");
  if (cases.size() == 1 && require && std::string(require) == "1") {
    std::fprintf(stderr, "GMMX_REQUIRE_OPENCL=1 but no OpenCL device was found: %s\n", error.c_str());
    std::abort();
  }
  return cases;
}

std::string backend_case_name(const ::testing::TestParamInfo<BackendCase>& info) { return info.param.name; }

rt::RuntimeOptions cpu_options(int threads) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = threads;
  return o;
}

std::optional<std::string> shared_data(const std::string& relative) {
  const std::filesystem::path p = std::filesystem::path(GMMX_SHARED_DATA_DIR) / relative;
  std::error_code ec;
  if (std::filesystem::exists(p, ec)) return std::filesystem::weakly_canonical(p, ec).string();
  return std::nullopt;
}

std::string source_dir() { return GMMX_SOURCE_DIR; }

int run_command(const std::string& command, std::string* out) {
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0)
    if (out) out->append(buf.data(), n);
  const int status = pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string temp_dir(const std::string& tag) {
  static std::mutex mutex;
  static std::vector<std::filesystem::path> created;
  std::lock_guard lock(mutex);
  auto base = std::filesystem::temp_directory_path() /
              ("gmmx-test-" + tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(created.size()));
  std::filesystem::remove_all(base);
  std::filesystem::create_directories(base);
  if (created.empty())
    std::atexit([] {
      std::error_code ec;
      for (const auto& p : created) std::filesystem::remove_all(p, ec);
    });
  created.push_back(base);
  return base.string();
}

}  // namespace gmmx::test
