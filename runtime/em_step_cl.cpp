// Windowed EM kernel: OpenCL host code (kernels/em_step.cl). The batch's points and windows are
// uploaded once and kept with the batch; per call only the constants and the group table go up and
// the float partials of every work-group come back, reduced here in double in group order.
#ifdef GMMX_HAVE_OPENCL
#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "runtime/em_step.h"
#include "runtime/opencl_context.h"

namespace gmmx::rt::detail {
namespace {

struct ClEmState {
  const ClContext* owner = nullptr;
  cl::Buffer x, y, z, windows, centres;
  cl::Kernel kernel;
  std::uint32_t local_size = 0;
  // Per-call buffers, grown on demand.
  cl::Buffer constants, groups, partials, ll_partials;
  std::size_t constants_cap = 0, groups_cap = 0, partials_cap = 0, ll_cap = 0;
};

template <class T>
cl::Buffer upload(const cl::Context& ctx, const std::vector<T>& v) {
  const std::size_t bytes = std::max<std::size_t>(sizeof(T), v.size() * sizeof(T));
  cl::Buffer b(ctx, CL_MEM_READ_ONLY, bytes);
  return b;
}

void ensure(const cl::Context& ctx, cl::Buffer& buf, std::size_t& cap, std::size_t bytes, cl_mem_flags flags) {
  bytes = std::max<std::size_t>(bytes, 16);
  if (bytes <= cap) return;
  buf = cl::Buffer(ctx, flags, bytes);
  cap = bytes;
}

ClEmState& state_for(ClContext& ctx, const EmBatch& batch) {
  auto* st = static_cast<ClEmState*>(batch.device_state.get());
  if (st && st->owner == &ctx) return *st;
  auto fresh = std::make_shared<ClEmState>();
  fresh->owner = &ctx;
  const cl::Context& c = ctx.context();
  const auto& q = ctx.queue();
  const std::size_t n = batch.point_count();
  fresh->x = upload(c, batch.x);
  fresh->y = upload(c, batch.y);
  fresh->z = upload(c, batch.z);
  std::vector<cl_uint> win(4 * batch.windows.size());
  std::vector<float> centres(3 * batch.windows.size());
  for (std::size_t i = 0; i < batch.windows.size(); ++i) {
    const auto& w = batch.windows[i];
    win[4 * i + 0] = w.point_offset;
    win[4 * i + 1] = w.point_count;
    win[4 * i + 2] = w.component_offset;
    win[4 * i + 3] = w.component_count;
    for (int k = 0; k < 3; ++k) centres[3 * i + static_cast<std::size_t>(k)] = w.centre[k];
  }
  fresh->windows = upload(c, win);
  fresh->centres = upload(c, centres);
  if (n > 0) {
    q.enqueueWriteBuffer(fresh->x, CL_FALSE, 0, n * sizeof(float), batch.x.data());
    q.enqueueWriteBuffer(fresh->y, CL_FALSE, 0, n * sizeof(float), batch.y.data());
    q.enqueueWriteBuffer(fresh->z, CL_FALSE, 0, n * sizeof(float), batch.z.data());
  }
  if (!win.empty()) {
    q.enqueueWriteBuffer(fresh->windows, CL_FALSE, 0, win.size() * sizeof(cl_uint), win.data());
    q.enqueueWriteBuffer(fresh->centres, CL_FALSE, 0, centres.size() * sizeof(float), centres.data());
  }
  q.finish();
  fresh->kernel = ctx.kernel("em_step.cl", "em_step");
  // Work-group size: 64 points, halved until the local arrays fit (resp: local * max components).
  const std::size_t local_mem = ctx.device().getInfo<CL_DEVICE_LOCAL_MEM_SIZE>();
  const std::size_t kernel_wg =
      fresh->kernel.getWorkGroupInfo<CL_KERNEL_WORK_GROUP_SIZE>(ctx.device());
  const std::size_t max_m = std::max<std::uint32_t>(1, batch.max_components());
  std::size_t local = std::min<std::size_t>(64, kernel_wg);
  while (local > 1 && local * (max_m + 4) * sizeof(float) > local_mem) local /= 2;
  if (local * (max_m + 4) * sizeof(float) > local_mem)
    throw std::runtime_error("em_step: " + std::to_string(max_m) + " components per window exceed the device's local memory");
  fresh->local_size = static_cast<std::uint32_t>(local);
  batch.device_state = fresh;
  return *fresh;
}

}  // namespace

void em_step_opencl(ClContext& ctx, const EmBatch& batch, std::span<const float> constants,
                    std::span<const std::uint32_t> active, EmStatistics& out) {
  auto lock = ctx.lock();
  try {
    ClEmState& st = state_for(ctx, batch);
    const cl::Context& c = ctx.context();
    const auto& q = ctx.queue();
    const std::uint32_t B = st.local_size;
    // Group table: window, first point, count, partial offset; groups of a window are consecutive.
    std::vector<cl_uint> groups;
    std::size_t partial_floats = 0;
    for (const std::uint32_t wi : active) {
      const auto& w = batch.windows[wi];
      for (std::uint32_t s = 0; s < w.point_count; s += B) {
        groups.insert(groups.end(), {wi, s, std::min(B, w.point_count - s), static_cast<cl_uint>(partial_floats)});
        partial_floats += std::size_t{w.component_count} * GMMX_EM_STAT_STRIDE;
      }
    }
    const std::size_t n_groups = groups.size() / 4;
    if (partial_floats > 0xffffffffu) throw std::runtime_error("em_step: partials exceed 2^32 floats");
    ensure(c, st.constants, st.constants_cap, constants.size_bytes(), CL_MEM_READ_ONLY);
    ensure(c, st.groups, st.groups_cap, groups.size() * sizeof(cl_uint), CL_MEM_READ_ONLY);
    ensure(c, st.partials, st.partials_cap, partial_floats * sizeof(float), CL_MEM_WRITE_ONLY);
    ensure(c, st.ll_partials, st.ll_cap, n_groups * sizeof(float), CL_MEM_WRITE_ONLY);
    std::vector<float> partials(partial_floats);
    std::vector<float> ll_partials(n_groups);
    if (n_groups > 0) {
      q.enqueueWriteBuffer(st.constants, CL_FALSE, 0, constants.size_bytes(), constants.data());
      q.enqueueWriteBuffer(st.groups, CL_FALSE, 0, groups.size() * sizeof(cl_uint), groups.data());
      cl::Kernel& k = st.kernel;
      k.setArg(0, st.x);
      k.setArg(1, st.y);
      k.setArg(2, st.z);
      k.setArg(3, st.windows);
      k.setArg(4, st.centres);
      k.setArg(5, st.constants);
      k.setArg(6, st.groups);
      k.setArg(7, st.partials);
      k.setArg(8, st.ll_partials);
      const std::size_t max_m = std::max<std::uint32_t>(1, batch.max_components());
      k.setArg(9, cl::Local(std::size_t{B} * max_m * sizeof(float)));
      k.setArg(10, cl::Local(3 * std::size_t{B} * sizeof(float)));
      k.setArg(11, cl::Local(std::size_t{B} * sizeof(float)));
      q.enqueueNDRangeKernel(k, cl::NullRange, cl::NDRange(n_groups * B), cl::NDRange(B));
      if (partial_floats > 0)
        q.enqueueReadBuffer(st.partials, CL_FALSE, 0, partial_floats * sizeof(float), partials.data());
      q.enqueueReadBuffer(st.ll_partials, CL_FALSE, 0, n_groups * sizeof(float), ll_partials.data());
      q.finish();
    }
    // Reduce in double, in group order.
    for (const std::uint32_t wi : active) {
      const auto& w = batch.windows[wi];
      std::fill_n(out.component.begin() + static_cast<std::ptrdiff_t>(std::size_t{w.component_offset} * GMMX_EM_STAT_STRIDE),
                  std::size_t{w.component_count} * GMMX_EM_STAT_STRIDE, 0.0);
      out.log_likelihood[wi] = 0.0;
    }
    for (std::size_t g = 0; g < n_groups; ++g) {
      const auto& w = batch.windows[groups[4 * g]];
      out.log_likelihood[groups[4 * g]] += static_cast<double>(ll_partials[g]);
      const float* src = partials.data() + groups[4 * g + 3];
      double* dst = out.component.data() + std::size_t{w.component_offset} * GMMX_EM_STAT_STRIDE;
      const std::size_t n = std::size_t{w.component_count} * GMMX_EM_STAT_STRIDE;
      for (std::size_t i = 0; i < n; ++i) dst[i] += static_cast<double>(src[i]);
    }
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

}  // namespace gmmx::rt::detail
#endif  // GMMX_HAVE_OPENCL
