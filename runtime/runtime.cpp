#include "runtime/runtime.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#ifdef GMMX_HAVE_OPENCL
#include "runtime/opencl_context.h"
#endif

namespace gmmx::rt {

namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

/// An integer in [lo, hi], the range of the matching command-line option.
int parse_int_env(const char* name, const char* value, long lo, long hi) {
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(value, &end, 10);
  if (end == value || *end != '\0' || errno != 0 || v < lo || v > hi)
    throw std::invalid_argument(std::string(name) + "='" + value + "' is not an integer in [" + std::to_string(lo) +
                                ", " + std::to_string(hi) + "]");
  return static_cast<int>(v);
}

}  // namespace

BackendChoice parse_backend(std::string_view text) {
  const std::string s = lower(text);
  if (s == "auto") return BackendChoice::Auto;
  if (s == "cpu") return BackendChoice::Cpu;
  if (s == "opencl" || s == "cl") return BackendChoice::OpenCL;
  throw std::invalid_argument("unknown backend '" + std::string(text) + "' (expected auto, cpu or opencl)");
}

std::string_view to_string(BackendChoice c) {
  switch (c) {
    case BackendChoice::Auto: return "auto";
    case BackendChoice::Cpu: return "cpu";
    case BackendChoice::OpenCL: return "opencl";
  }
  return "?";
}

std::string_view to_string(BackendKind k) { return k == BackendKind::Cpu ? "cpu" : "opencl"; }

RuntimeOptions options_from_environment(RuntimeOptions base) {
  if (const char* b = std::getenv("GMMX_BACKEND"); b && *b) base.backend = parse_backend(b);
  if (const char* d = std::getenv("GMMX_DEVICE"); d && *d) base.device = parse_int_env("GMMX_DEVICE", d, -1, kMaxDevice);
  if (const char* t = std::getenv("GMMX_THREADS"); t && *t) base.threads = parse_int_env("GMMX_THREADS", t, 0, kMaxThreads);
  if (const char* r = std::getenv("GMMX_REQUIRE_OPENCL"); r && *r) base.strict = parse_int_env("GMMX_REQUIRE_OPENCL", r, 0, 1) == 1;
  return base;
}

std::string describe_exception(const std::exception& e) {
#ifdef GMMX_HAVE_OPENCL
  if (const auto* ce = dynamic_cast<const cl::Error*>(&e))
    return std::string(ce->what()) + " failed with " + cl_error_name(ce->err());
#endif
  return e.what();
}

Runtime::Runtime(RuntimeOptions options) : options_(options), budget_(options.threads) {
  if (options_.backend == BackendChoice::Cpu) return;
#ifdef GMMX_HAVE_OPENCL
  std::string error;
  const auto devices = list_opencl_devices(&error);
  int chosen = -1;
  if (options_.device >= 0) {
    if (options_.device < static_cast<int>(devices.size())) {
      chosen = options_.device;
    } else {
      error = "OpenCL device " + std::to_string(options_.device) + " does not exist (" +
              std::to_string(devices.size()) + " found; see `gmmx devices`)";
    }
  } else {
    for (const auto& d : devices) {
      if (d.is_gpu) {
        chosen = d.index;
        break;
      }
    }
    if (chosen < 0 && options_.backend == BackendChoice::OpenCL && !devices.empty()) chosen = 0;
    if (chosen < 0 && error.empty()) error = devices.empty() ? "no OpenCL device found" : "no OpenCL GPU found";
  }
  if (chosen >= 0) {
    try {
      cl_ = ClContext::shared(chosen);
      device_ = cl_->info();
      return;
    } catch (const std::exception& e) {
      error = describe_exception(e);
    }
  }
  // auto without a GPU is the documented CPU choice, not a failure worth a warning.
  if (options_.backend == BackendChoice::Auto && options_.device < 0 && chosen < 0) {
    fallback_reason_ = error;
    return;
  }
  fall_back_to_cpu(error);
#else
  if (options_.backend == BackendChoice::OpenCL) fall_back_to_cpu("gmmx was built without OpenCL (GMMX_WITH_OPENCL=OFF)");
#endif
}

Runtime::~Runtime() = default;

std::string Runtime::describe() const {
  std::lock_guard lock(state_mutex_);
  if (cl_) return "opencl: " + device_->name + " [" + device_->platform + "]";
  return "cpu (" + std::to_string(budget_.threads()) + (budget_.threads() == 1 ? " thread)" : " threads)");
}

void Runtime::fall_back_to_cpu(std::string_view reason) {
  if (options_.strict) throw std::runtime_error("OpenCL backend failed: " + std::string(reason));
  std::lock_guard lock(state_mutex_);
  const bool was_opencl = cl_ != nullptr;
  cl_.reset();
  device_.reset();
  if (!fallback_reason_.empty()) return;  // one warning per runtime
  fallback_reason_ = std::string(reason);
  if (!options_.quiet)
    std::fprintf(stderr, "gmmx: warning: %s; %s the CPU fallback\n", fallback_reason_.c_str(),
                 was_opencl ? "switching to" : "using");
}

#ifndef GMMX_HAVE_OPENCL
std::vector<DeviceInfo> list_opencl_devices(std::string* error) {
  if (error) *error = "gmmx was built without OpenCL";
  return {};
}
#endif

}  // namespace gmmx::rt
