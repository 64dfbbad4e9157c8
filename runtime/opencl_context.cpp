#ifdef GMMX_HAVE_OPENCL
#include "runtime/opencl_context.h"

#include <cstdio>
#include <stdexcept>
#include <vector>

#include "runtime/kernel_sources.h"

namespace gmmx::rt {

namespace {

struct Enumerated {
  cl::Device device;
  DeviceInfo info;
};

std::vector<Enumerated> enumerate(std::string* error) {
  std::vector<Enumerated> out;
  try {
    std::vector<cl::Platform> platforms;
    cl_int err = cl::Platform::get(&platforms);
    if (err != CL_SUCCESS || platforms.empty()) {
      if (error) *error = "no OpenCL platform (is an ICD such as pocl-opencl-icd or a GPU driver installed?)";
      return out;
    }
    for (const auto& p : platforms) {
      std::vector<cl::Device> devices;
      try {
        p.getDevices(CL_DEVICE_TYPE_ALL, &devices);
      } catch (const cl::Error&) {
        continue;  // CL_DEVICE_NOT_FOUND on a platform without devices
      }
      for (const auto& d : devices) {
        DeviceInfo info;
        info.index = static_cast<int>(out.size());
        info.platform = p.getInfo<CL_PLATFORM_NAME>();
        info.name = d.getInfo<CL_DEVICE_NAME>();
        info.vendor = d.getInfo<CL_DEVICE_VENDOR>();
        info.version = d.getInfo<CL_DEVICE_VERSION>();
        const auto type = d.getInfo<CL_DEVICE_TYPE>();
        info.is_gpu = (type & CL_DEVICE_TYPE_GPU) != 0;
        info.type = info.is_gpu ? "gpu"
                    : (type & CL_DEVICE_TYPE_CPU)         ? "cpu"
                    : (type & CL_DEVICE_TYPE_ACCELERATOR) ? "accelerator"
                                                          : "other";
        info.fp64 = d.getInfo<CL_DEVICE_EXTENSIONS>().find("cl_khr_fp64") != std::string::npos;
        info.compute_units = d.getInfo<CL_DEVICE_MAX_COMPUTE_UNITS>();
        info.global_mem_bytes = static_cast<std::size_t>(d.getInfo<CL_DEVICE_GLOBAL_MEM_SIZE>());
        info.max_work_group_size = d.getInfo<CL_DEVICE_MAX_WORK_GROUP_SIZE>();
        out.push_back({d, std::move(info)});
      }
    }
    if (out.empty() && error) *error = "OpenCL platforms found but no device";
  } catch (const cl::Error& e) {
    if (error) *error = std::string("OpenCL enumeration failed: ") + e.what() + " " + cl_error_name(e.err());
    out.clear();
  } catch (const std::exception& e) {
    if (error) *error = std::string("OpenCL enumeration failed: ") + e.what();
    out.clear();
  }
  return out;
}

}  // namespace

std::vector<DeviceInfo> list_opencl_devices(std::string* error) {
  std::vector<DeviceInfo> out;
  for (auto& e : enumerate(error)) out.push_back(std::move(e.info));
  return out;
}

std::shared_ptr<ClContext> ClContext::shared(int device_index) {
  static std::mutex mutex;
  static std::map<int, std::weak_ptr<ClContext>> contexts;
  std::lock_guard lock(mutex);
  if (auto existing = contexts[device_index].lock()) return existing;
  std::string error;
  auto devices = enumerate(&error);
  if (device_index < 0 || device_index >= static_cast<int>(devices.size()))
    throw std::runtime_error("OpenCL device " + std::to_string(device_index) + " not available" +
                             (error.empty() ? std::string() : ": " + error));
  auto ctx = std::make_shared<ClContext>(devices[static_cast<std::size_t>(device_index)].device,
                                         devices[static_cast<std::size_t>(device_index)].info);
  contexts[device_index] = ctx;
  // Keep the context alive for the process: rebuilding programs per Runtime would cost seconds.
  static std::vector<std::shared_ptr<ClContext>> keep_alive;
  keep_alive.push_back(ctx);
  return ctx;
}

ClContext::ClContext(cl::Device device, DeviceInfo info)
    : device_(std::move(device)), info_(std::move(info)) {
  try {
    context_ = cl::Context(device_);
    queue_ = cl::CommandQueue(context_, device_);
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

const cl::Program& ClContext::program(std::string_view file, std::string_view options) {
  std::lock_guard lock(program_mutex_);
  auto key = std::make_pair(std::string(file), std::string(options));
  if (auto it = programs_.find(key); it != programs_.end()) return it->second;
  const std::string source = expand_kernel_source("kernels/" + std::string(file));
  std::string build_options = "-cl-std=CL1.2 -I" GMMX_RANDOM123_INCLUDE_DIR " " + std::string(options);
  if (info_.fp64) build_options += " -DGMMX_HAVE_FP64=1";
  cl::Program program(context_, source);
  try {
    program.build(std::vector<cl::Device>{device_}, build_options.c_str());
  } catch (const cl::Error& e) {
    std::string log;
    try {
      log = program.getBuildInfo<CL_PROGRAM_BUILD_LOG>(device_);
    } catch (...) {
    }
    throw std::runtime_error("building kernels/" + std::string(file) + " for " + info_.name + " failed (" +
                             cl_error_name(e.err()) + "):\n" + log);
  }
  return programs_.emplace(std::move(key), std::move(program)).first->second;
}

cl::Kernel ClContext::kernel(std::string_view file, const char* name, std::string_view options) {
  const cl::Program& p = program(file, options);
  try {
    return cl::Kernel(p, name);
  } catch (const cl::Error& e) {
    throw std::runtime_error("kernel " + std::string(name) + " in kernels/" + std::string(file) + ": " +
                             cl_error_name(e.err()));
  }
}

std::string cl_error_name(int code) {
  const char* name = "unknown OpenCL error";
  switch (code) {
#define GMMX_CL_ERR(x) \
  case x: name = #x; break;
    GMMX_CL_ERR(CL_DEVICE_NOT_FOUND)
    GMMX_CL_ERR(CL_DEVICE_NOT_AVAILABLE)
    GMMX_CL_ERR(CL_COMPILER_NOT_AVAILABLE)
    GMMX_CL_ERR(CL_MEM_OBJECT_ALLOCATION_FAILURE)
    GMMX_CL_ERR(CL_OUT_OF_RESOURCES)
    GMMX_CL_ERR(CL_OUT_OF_HOST_MEMORY)
    GMMX_CL_ERR(CL_BUILD_PROGRAM_FAILURE)
    GMMX_CL_ERR(CL_INVALID_VALUE)
    GMMX_CL_ERR(CL_INVALID_DEVICE)
    GMMX_CL_ERR(CL_INVALID_CONTEXT)
    GMMX_CL_ERR(CL_INVALID_COMMAND_QUEUE)
    GMMX_CL_ERR(CL_INVALID_MEM_OBJECT)
    GMMX_CL_ERR(CL_INVALID_BUILD_OPTIONS)
    GMMX_CL_ERR(CL_INVALID_PROGRAM)
    GMMX_CL_ERR(CL_INVALID_PROGRAM_EXECUTABLE)
    GMMX_CL_ERR(CL_INVALID_KERNEL_NAME)
    GMMX_CL_ERR(CL_INVALID_KERNEL)
    GMMX_CL_ERR(CL_INVALID_ARG_INDEX)
    GMMX_CL_ERR(CL_INVALID_ARG_VALUE)
    GMMX_CL_ERR(CL_INVALID_ARG_SIZE)
    GMMX_CL_ERR(CL_INVALID_KERNEL_ARGS)
    GMMX_CL_ERR(CL_INVALID_WORK_DIMENSION)
    GMMX_CL_ERR(CL_INVALID_WORK_GROUP_SIZE)
    GMMX_CL_ERR(CL_INVALID_WORK_ITEM_SIZE)
    GMMX_CL_ERR(CL_INVALID_GLOBAL_OFFSET)
    GMMX_CL_ERR(CL_INVALID_BUFFER_SIZE)
    GMMX_CL_ERR(CL_INVALID_GLOBAL_WORK_SIZE)
#undef GMMX_CL_ERR
    case -1001: name = "CL_PLATFORM_NOT_FOUND_KHR"; break;
    default: break;
  }
  return std::string(name) + " (" + std::to_string(code) + ")";
}

void throw_cl_error(const cl::Error& e) {
  throw std::runtime_error(std::string(e.what()) + " failed with " + cl_error_name(e.err()));
}

}  // namespace gmmx::rt
#endif  // GMMX_HAVE_OPENCL
