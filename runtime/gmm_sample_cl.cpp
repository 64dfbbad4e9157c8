// GMM sampling kernel: OpenCL host code (kernels/gmm_sample.cl).
#ifdef GMMX_HAVE_OPENCL
#include <algorithm>
#include <vector>

#include "runtime/gmm_sample.h"
#include "runtime/opencl_context.h"

namespace gmmx::rt::detail {

/// Draws the batch into a device buffer (3 floats per sample) without reading it back: enqueued on
/// the context's in-order queue, so later commands on it see the samples.
cl::Buffer gmm_sample_buffer(ClContext& ctx, const SampleBatch& batch) {
  const std::size_t M = batch.component_count();
  const std::size_t N = batch.sample_count();
  std::vector<cl_uint> keys(2 * M);
  for (std::size_t m = 0; m < M; ++m) {
    keys[2 * m] = static_cast<cl_uint>(batch.keys[m]);
    keys[2 * m + 1] = static_cast<cl_uint>(batch.keys[m] >> 32);
  }
  try {
    const cl::Context& c = ctx.context();
    cl::Buffer factors(c, CL_MEM_READ_ONLY, std::max<std::size_t>(16, batch.factors.size() * sizeof(float)));
    cl::Buffer kbuf(c, CL_MEM_READ_ONLY, std::max<std::size_t>(16, keys.size() * sizeof(cl_uint)));
    cl::Buffer offsets(c, CL_MEM_READ_ONLY, batch.offsets.size() * sizeof(cl_uint));
    cl::Buffer result(c, CL_MEM_READ_WRITE, std::max<std::size_t>(16, 3 * N * sizeof(float)));
    cl::Kernel k = ctx.kernel("gmm_sample.cl", "gmm_sample");
    auto lock = ctx.lock();
    const auto& q = ctx.queue();
    // Blocking writes: the buffer is returned before any read, and keys is local.
    if (M > 0) {
      q.enqueueWriteBuffer(factors, CL_TRUE, 0, batch.factors.size() * sizeof(float), batch.factors.data());
      q.enqueueWriteBuffer(kbuf, CL_TRUE, 0, keys.size() * sizeof(cl_uint), keys.data());
    }
    q.enqueueWriteBuffer(offsets, CL_TRUE, 0, batch.offsets.size() * sizeof(cl_uint), batch.offsets.data());
    k.setArg(0, factors);
    k.setArg(1, kbuf);
    k.setArg(2, offsets);
    k.setArg(3, static_cast<cl_uint>(M));
    k.setArg(4, static_cast<cl_uint>(N));
    k.setArg(5, static_cast<cl_uint>(batch.seed));
    k.setArg(6, static_cast<cl_uint>(batch.seed >> 32));
    k.setArg(7, result);
    const std::size_t local = 64;
    const std::size_t global = (N + local - 1) / local * local;
    if (global > 0) q.enqueueNDRangeKernel(k, cl::NullRange, cl::NDRange(global), cl::NDRange(local));
    return result;
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

void gmm_sample_opencl(ClContext& ctx, const SampleBatch& batch, std::span<float> out) {
  const cl::Buffer result = gmm_sample_buffer(ctx, batch);
  if (out.empty()) return;
  try {
    auto lock = ctx.lock();
    ctx.queue().enqueueReadBuffer(result, CL_TRUE, 0, out.size_bytes(), out.data());
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

}  // namespace gmmx::rt::detail
#endif
