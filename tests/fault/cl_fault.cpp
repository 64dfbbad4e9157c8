// Fault injection for the OpenCL path, without a hook in gmmx: a library loaded with LD_PRELOAD
// ahead of the ICD loader that makes chosen OpenCL calls fail as a broken driver or a full device
// would (tests/test_fault_injection.cpp):
//   GMMX_FAULT_CL_BUILD=1          every clBuildProgram fails with CL_BUILD_PROGRAM_FAILURE
//   GMMX_FAULT_CL_ALLOC_AFTER=N    clCreateBuffer succeeds N times, then fails with
//                                  CL_MEM_OBJECT_ALLOCATION_FAILURE (a device out of memory mid-run)
// Every other call, and these when not failing, go to the real loader (dlsym(RTLD_NEXT, ...)).
#include <dlfcn.h>

#include <atomic>
#include <cstdlib>

#include <CL/cl.h>

namespace {

long env_long(const char* name, long fallback) {
  const char* v = std::getenv(name);
  if (!v || !*v) return fallback;
  char* end = nullptr;
  const long n = std::strtol(v, &end, 10);
  return *end == '\0' ? n : fallback;
}

template <typename Fn>
Fn real(const char* name) {
  return reinterpret_cast<Fn>(dlsym(RTLD_NEXT, name));
}

std::atomic<long> buffers_created{0};

}  // namespace

extern "C" {

CL_API_ENTRY cl_int CL_API_CALL clBuildProgram(cl_program program, cl_uint num_devices, const cl_device_id* device_list,
                                               const char* options,
                                               void(CL_CALLBACK* pfn_notify)(cl_program, void*), void* user_data) {
  if (env_long("GMMX_FAULT_CL_BUILD", 0) == 1) return CL_BUILD_PROGRAM_FAILURE;
  using Fn = cl_int (*)(cl_program, cl_uint, const cl_device_id*, const char*, void(CL_CALLBACK*)(cl_program, void*),
                        void*);
  static const Fn next = real<Fn>("clBuildProgram");
  return next ? next(program, num_devices, device_list, options, pfn_notify, user_data) : CL_INVALID_PLATFORM;
}

CL_API_ENTRY cl_mem CL_API_CALL clCreateBuffer(cl_context context, cl_mem_flags flags, size_t size, void* host_ptr,
                                               cl_int* errcode_ret) {
  const long after = env_long("GMMX_FAULT_CL_ALLOC_AFTER", -1);
  if (after >= 0 && buffers_created.fetch_add(1) >= after) {
    if (errcode_ret) *errcode_ret = CL_MEM_OBJECT_ALLOCATION_FAILURE;
    return nullptr;
  }
  using Fn = cl_mem (*)(cl_context, cl_mem_flags, size_t, void*, cl_int*);
  static const Fn next = real<Fn>("clCreateBuffer");
  if (!next) {
    if (errcode_ret) *errcode_ret = CL_INVALID_PLATFORM;
    return nullptr;
  }
  return next(context, flags, size, host_ptr, errcode_ret);
}

}  // extern "C"
