#pragma once
// Backend discovery and selection: the one object the pipeline hands to every kernel call.
//
//   --backend auto|cpu|opencl (or GMMX_BACKEND), --device N (or GMMX_DEVICE), --threads N (or GMMX_THREADS)
//
// auto takes the first OpenCL GPU if there is one, else the CPU fallback. opencl takes device N (or
// the first device of any type, PoCL's CPU device included). A missing ICD, no device, a failed
// program build or a device error falls back to the CPU with one clear warning on stderr, unless the
// runtime is strict (tests that must exercise the OpenCL path), in which case the error is thrown.

#include <cstddef>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "runtime/thread_budget.h"
#include "runtime/timer.h"

namespace gmmx::rt {

enum class BackendChoice { Auto, Cpu, OpenCL };
enum class BackendKind { Cpu, OpenCL };

/// "auto", "cpu" or "opencl" (case-insensitive); throws std::invalid_argument otherwise.
BackendChoice parse_backend(std::string_view text);
std::string_view to_string(BackendChoice c);
std::string_view to_string(BackendKind k);

/// One OpenCL device as enumerated across all platforms; index is the --device number.
struct DeviceInfo {
  int index = 0;
  std::string platform;
  std::string name;
  std::string vendor;
  std::string version;
  std::string type;  ///< "gpu", "cpu", "accelerator" or "other"
  bool is_gpu = false;
  bool fp64 = false;
  unsigned compute_units = 0;
  std::size_t global_mem_bytes = 0;
  std::size_t max_work_group_size = 0;
};

/// All OpenCL devices. Never throws: with no ICD or no platform the list is empty and, if error is
/// given, it receives the reason.
std::vector<DeviceInfo> list_opencl_devices(std::string* error = nullptr);

struct RuntimeOptions {
  BackendChoice backend = BackendChoice::Auto;
  int device = -1;     ///< -1: first GPU for auto, first device for opencl
  int threads = 0;     ///< <= 0: ThreadBudget::default_threads()
  /// Throw instead of falling back to the CPU when the OpenCL backend that was asked for (opencl, a
  /// --device, or the GPU auto found) is missing or fails (tests of the OpenCL path, CLI
  /// --require-opencl / GMMX_REQUIRE_OPENCL=1). auto without a GPU still takes the CPU.
  bool strict = false;
  bool quiet = false;  ///< suppress the fallback warning (it is still recorded in fallback_reason())
};

/// Largest --device / GMMX_DEVICE index and --threads / GMMX_THREADS budget accepted.
inline constexpr int kMaxDevice = 1024;
inline constexpr int kMaxThreads = 1024;

/// Overrides fields of base from GMMX_BACKEND, GMMX_DEVICE (-1..kMaxDevice), GMMX_THREADS
/// (0..kMaxThreads, 0: the default) and GMMX_REQUIRE_OPENCL (0 or 1: strict) when they are set.
/// Throws std::invalid_argument on a malformed or out-of-range value.
RuntimeOptions options_from_environment(RuntimeOptions base = {});

class ClContext;  // runtime/opencl_context.h; runtime-internal

/// e.what(), with the decoded OpenCL error code when e is a cl::Error.
std::string describe_exception(const std::exception& e);

class Runtime {
 public:
  explicit Runtime(RuntimeOptions options = {});
  ~Runtime();
  Runtime(const Runtime&) = delete;
  Runtime& operator=(const Runtime&) = delete;

  BackendKind backend() const { return cl_shared() ? BackendKind::OpenCL : BackendKind::Cpu; }
  /// "cpu (2 threads)" or "opencl: <device> [<platform>]".
  std::string describe() const;
  const RuntimeOptions& options() const { return options_; }
  std::optional<DeviceInfo> device() const {
    std::lock_guard lock(state_mutex_);
    return device_;
  }
  /// Why the runtime is on the CPU although OpenCL was asked for or possible; empty otherwise.
  std::string fallback_reason() const {
    std::lock_guard lock(state_mutex_);
    return fallback_reason_;
  }

  const ThreadBudget& threads() const { return budget_; }
  Profiler& profiler() { return profiler_; }

  /// The OpenCL state; null on the CPU backend. Only runtime/ code uses it.
  ClContext* opencl() const { return cl_shared().get(); }

  /// Switches to the CPU for good, printing one warning (unless quiet). Throws
  /// std::runtime_error instead when strict.
  void fall_back_to_cpu(std::string_view reason);

  /// The dispatch pattern of every kernel: run on OpenCL if selected; on any exception from it, fall
  /// back (or rethrow when strict) and run the CPU body.
  ///
  /// A Runtime may be used from several threads at once (real-time exploration maps and plans
  /// concurrently): the backend switch is guarded, the profiler is thread-safe, each ClContext
  /// serialises its queue, and CPU bodies run inside the shared thread budget.
  template <class ClFn, class CpuFn>
  void dispatch(std::string_view kernel, ClFn&& on_opencl, CpuFn&& on_cpu) {
    ScopedTimer timer(&profiler_, kernel);
    if (const std::shared_ptr<ClContext> cl = cl_shared()) {
      try {
        on_opencl(*cl);
        return;
      } catch (const std::exception& e) {
        fall_back_to_cpu(std::string(kernel) + ": " + describe_exception(e));
      }
    }
    on_cpu(budget_);
  }

 private:
  RuntimeOptions options_;
  ThreadBudget budget_;
  Profiler profiler_;
  std::shared_ptr<ClContext> cl_shared() const {
    std::lock_guard lock(state_mutex_);
    return cl_;
  }

  mutable std::mutex state_mutex_;  ///< guards cl_, device_ and fallback_reason_ after construction
  std::shared_ptr<ClContext> cl_;
  std::optional<DeviceInfo> device_;
  std::string fallback_reason_;
};

}  // namespace gmmx::rt
