#pragma once
// OpenCL state behind the kernel API: one context and in-order queue per device, shared by every
// Runtime in the process, and a cache of built programs keyed by (kernel file, build options), so
// each program is compiled once per process (PoCL takes seconds per build). Runtime-internal: the
// pipeline never includes this header.
#ifndef GMMX_HAVE_OPENCL
#error "runtime/opencl_context.h needs the OpenCL backend (GMMX_WITH_OPENCL=ON)"
#endif

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <utility>

#include <CL/opencl.hpp>

#include "runtime/runtime.h"

namespace gmmx::rt {

class ClContext {
 public:
  /// The process-wide context for the device with the given global index. Throws
  /// std::runtime_error if there is no such device or the context cannot be created.
  static std::shared_ptr<ClContext> shared(int device_index);

  const cl::Context& context() const { return context_; }
  const cl::Device& device() const { return device_; }
  /// In-order queue. Calls on one ClContext are serialised by lock(); kernels hold it while they
  /// enqueue and wait.
  const cl::CommandQueue& queue() const { return queue_; }
  std::unique_lock<std::mutex> lock() const { return std::unique_lock(mutex_); }
  const DeviceInfo& info() const { return info_; }

  /// The built program of kernels/<file> (e.g. "em_step.cl") with extra build options. Throws
  /// std::runtime_error with the build log on failure.
  const cl::Program& program(std::string_view file, std::string_view options = {});
  cl::Kernel kernel(std::string_view file, const char* name, std::string_view options = {});

  ClContext(cl::Device device, DeviceInfo info);

 private:
  cl::Device device_;
  cl::Context context_;
  cl::CommandQueue queue_;
  DeviceInfo info_;
  mutable std::mutex mutex_;
  std::mutex program_mutex_;
  std::map<std::pair<std::string, std::string>, cl::Program> programs_;
};

/// "CL_OUT_OF_RESOURCES (-5)" for an OpenCL error code.
std::string cl_error_name(int code);

/// Throws std::runtime_error with the call name and the decoded error.
[[noreturn]] void throw_cl_error(const cl::Error& e);

}  // namespace gmmx::rt
