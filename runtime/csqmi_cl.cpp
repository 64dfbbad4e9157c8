// OpenCL host code of the CSQMI kernel (kernels/csqmi.cl csqmi_beams).
#ifdef GMMX_HAVE_OPENCL
#include <algorithm>
#include <cstdint>
#include <vector>

#include "runtime/csqmi.h"
#include "runtime/opencl_context.h"

namespace gmmx::rt {

void csqmi_cl(ClContext& ctx, const CsqmiGrid& grid, std::span<const float> endpoints, std::span<const float> beams,
              int n_steps, float delta, float r_max, float inv_4s2, int band, const std::vector<float>& kern,
              float certain_free_lo, float certain_occ_lo, std::span<float> out) {
  const std::size_t n_end = endpoints.size() / 4, n_beams = beams.size() / 3, n = out.size();
  try {
    cl::Kernel k = ctx.kernel("csqmi.cl", "csqmi_beams");
    const cl::Context& c = ctx.context();
    auto ro = [&](const void* p, std::size_t bytes) {
      return cl::Buffer(c, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bytes, const_cast<void*>(p));
    };
    cl::Buffer lo = ro(grid.log_odds.data(), grid.log_odds.size_bytes());
    cl::Buffer obs = ro(grid.observed.data(), grid.observed.size_bytes());
    cl::Buffer ends = ro(endpoints.data(), endpoints.size_bytes());
    cl::Buffer dirs = ro(beams.data(), beams.size_bytes());
    cl::Buffer kw = ro(kern.data(), kern.size() * sizeof(float));
    cl::Buffer result(c, CL_MEM_WRITE_ONLY, n * sizeof(float));
    int a = 0;
    k.setArg(a++, lo);
    k.setArg(a++, obs);
    k.setArg(a++, static_cast<cl_int>(grid.spec.dims.x()));
    k.setArg(a++, static_cast<cl_int>(grid.spec.dims.y()));
    k.setArg(a++, static_cast<cl_int>(grid.spec.dims.z()));
    k.setArg(a++, grid.spec.origin_m.x());
    k.setArg(a++, grid.spec.origin_m.y());
    k.setArg(a++, grid.spec.origin_m.z());
    k.setArg(a++, grid.spec.resolution_m);
    k.setArg(a++, ends);
    k.setArg(a++, static_cast<cl_int>(n_end));
    k.setArg(a++, dirs);
    k.setArg(a++, static_cast<cl_int>(n_beams));
    k.setArg(a++, static_cast<cl_int>(n_steps));
    k.setArg(a++, delta);
    k.setArg(a++, r_max);
    k.setArg(a++, inv_4s2);
    k.setArg(a++, static_cast<cl_int>(band));
    k.setArg(a++, kw);
    k.setArg(a++, certain_free_lo);
    k.setArg(a++, certain_occ_lo);
    k.setArg(a++, result);
    auto lock = ctx.lock();
    const cl::CommandQueue& q = ctx.queue();
    const std::size_t kLocal = std::clamp<std::size_t>(ctx.info().max_work_group_size, 1, 64);
    const std::size_t global = (n + kLocal - 1) / kLocal * kLocal;
    q.enqueueNDRangeKernel(k, cl::NullRange, cl::NDRange(global), cl::NDRange(kLocal));
    q.enqueueReadBuffer(result, CL_TRUE, 0, n * sizeof(float), out.data());
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

}  // namespace gmmx::rt
#endif
