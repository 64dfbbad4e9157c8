// Ray-box kernel: OpenCL host code (kernels/ray_box.cl).
#ifdef GMMX_HAVE_OPENCL
#include <algorithm>

#include "runtime/opencl_context.h"
#include "runtime/ray_box.h"

namespace gmmx::rt::detail {

void ray_box_opencl(ClContext& ctx, const RayBoxBatch& batch, std::span<const std::uint32_t> origin_of,
                    std::span<std::uint32_t> masks) {
  const std::size_t N = batch.segment_count(), B = batch.box_count();
  try {
    const cl::Context& c = ctx.context();
    const auto bytes = [](std::size_t n) { return std::max<std::size_t>(16, n); };
    cl::Buffer origins(c, CL_MEM_READ_ONLY, bytes(batch.origins_m.size() * sizeof(float)));
    cl::Buffer of(c, CL_MEM_READ_ONLY, bytes(N * sizeof(cl_uint)));
    cl::Buffer ends(c, CL_MEM_READ_ONLY, bytes(batch.endpoints_m.size() * sizeof(float)));
    cl::Buffer boxes(c, CL_MEM_READ_ONLY, bytes(batch.boxes_m.size() * sizeof(float)));
    cl::Buffer out(c, CL_MEM_WRITE_ONLY, bytes(N * sizeof(cl_uint)));
    cl::Kernel k = ctx.kernel("ray_box.cl", "ray_box");
    auto lock = ctx.lock();
    const auto& q = ctx.queue();
    q.enqueueWriteBuffer(origins, CL_FALSE, 0, batch.origins_m.size() * sizeof(float), batch.origins_m.data());
    q.enqueueWriteBuffer(of, CL_FALSE, 0, N * sizeof(cl_uint), origin_of.data());
    q.enqueueWriteBuffer(ends, CL_FALSE, 0, batch.endpoints_m.size() * sizeof(float), batch.endpoints_m.data());
    if (B > 0) q.enqueueWriteBuffer(boxes, CL_FALSE, 0, batch.boxes_m.size() * sizeof(float), batch.boxes_m.data());
    k.setArg(0, origins);
    k.setArg(1, of);
    k.setArg(2, ends);
    k.setArg(3, boxes);
    k.setArg(4, static_cast<cl_uint>(N));
    k.setArg(5, static_cast<cl_uint>(B));
    k.setArg(6, out);
    const std::size_t local = 64;
    q.enqueueNDRangeKernel(k, cl::NullRange, cl::NDRange((N + local - 1) / local * local), cl::NDRange(local));
    q.enqueueReadBuffer(out, CL_TRUE, 0, N * sizeof(cl_uint), masks.data());
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

}  // namespace gmmx::rt::detail
#endif
