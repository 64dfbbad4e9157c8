// OpenCL host code of the batched ray-tracing kernel: pass 1 (kernels/raytrace.cl raytrace_mark).
#ifdef GMMX_HAVE_OPENCL
#include <algorithm>
#include <cstdint>
#include <vector>

#include "runtime/opencl_context.h"
#include "runtime/raytrace.h"

namespace gmmx::rt {

namespace detail {
cl::Buffer gmm_sample_buffer(ClContext& ctx, const SampleBatch& batch);  // runtime/gmm_sample_cl.cpp
}  // namespace detail

namespace {

/// A read-only device copy of host data, made at creation (the caller's spans are not retained).
cl::Buffer read_only(ClContext& ctx, const void* p, std::size_t bytes) {
  return cl::Buffer(ctx.context(), CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bytes, const_cast<void*>(p));
}

/// Stopping walks on the device (kernels/raytrace.h step 5): the grid's occupied cells, to which
/// raytrace_mark_ends adds the batch's occupied end cells, and the target cells (empty: all).
struct StopBuffers {
  std::span<const std::uint32_t> barrier;
  std::span<const std::uint32_t> target;
};

/// Pass 1 on the device for n rays whose origins, end points and occupancy flags are already in
/// device buffers (laid out as in RayBatch). stop: stopping walks (boxes is then the whole grid).
void raytrace_buffers(ClContext& ctx, const cl::Buffer& origins, const cl::Buffer& ends, const cl::Buffer& occ,
                      std::size_t n, std::span<const std::uint32_t> group_begin, const GridSpec& grid,
                      std::span<const CellBox> boxes, float max_range_m, std::vector<std::uint32_t>& marks,
                      const StopBuffers* stop = nullptr) {
  const std::size_t words = mark_word_count(grid);
  try {
    // Correctly rounded float division and sqrt, as on the CPU, so both backends pick the same voxels.
    cl::Kernel k = ctx.kernel("raytrace.cl", "raytrace_mark", "-cl-fp32-correctly-rounded-divide-sqrt");
    const cl::Context& c = ctx.context();
    std::vector<cl_int> box_ints;
    for (const CellBox& b : boxes) {
      for (int a = 0; a < 3; ++a) box_ints.push_back(b.lo[a]);
      for (int a = 0; a < 3; ++a) box_ints.push_back(b.hi[a]);
    }
    const std::uint32_t one_group[2] = {0u, static_cast<std::uint32_t>(n)};
    const bool per_ray = group_begin.empty();
    const std::uint32_t* gb = per_ray ? one_group : group_begin.data();
    const std::size_t gb_size = per_ray ? 2 : group_begin.size();
    cl::Buffer groups = read_only(ctx, gb, gb_size * sizeof(std::uint32_t));
    cl::Buffer box_buf = read_only(ctx, box_ints.data(), box_ints.size() * sizeof(cl_int));
    cl::Buffer mask(c, CL_MEM_READ_WRITE, words * sizeof(cl_uint));
    // Plain walks read neither mask: one one-word buffer stands in for both.
    const cl_uint none = 0;
    const cl::Buffer unused = stop && !stop->target.empty() ? cl::Buffer() : read_only(ctx, &none, sizeof none);
    cl::Buffer barrier = stop ? cl::Buffer(c, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, words * sizeof(cl_uint),
                                           const_cast<std::uint32_t*>(stop->barrier.data()))
                              : unused;
    cl::Buffer target = stop && !stop->target.empty() ? read_only(ctx, stop->target.data(), words * sizeof(cl_uint))
                                                      : unused;
    const cl_int stop_mode = stop == nullptr ? 0 : (stop->target.empty() ? 1 : 2);

    int a = 0;
    k.setArg(a++, origins);
    k.setArg(a++, ends);
    k.setArg(a++, occ);
    k.setArg(a++, groups);
    k.setArg(a++, static_cast<cl_uint>(gb_size - 1));
    k.setArg(a++, static_cast<cl_uint>(per_ray ? 1u : 0u));
    k.setArg(a++, static_cast<cl_uint>(n));
    k.setArg(a++, box_buf);
    k.setArg(a++, static_cast<cl_uint>(boxes.size()));
    k.setArg(a++, grid.origin_m.x());
    k.setArg(a++, grid.origin_m.y());
    k.setArg(a++, grid.origin_m.z());
    k.setArg(a++, 1.0f / grid.resolution_m);
    k.setArg(a++, max_range_m);
    k.setArg(a++, static_cast<cl_int>(grid.dims.x()));
    k.setArg(a++, static_cast<cl_int>(grid.dims.y()));
    k.setArg(a++, mask);
    k.setArg(a++, stop_mode);
    k.setArg(a++, barrier);
    k.setArg(a++, target);

    auto lock = ctx.lock();
    const cl::CommandQueue& q = ctx.queue();
    q.enqueueFillBuffer(mask, cl_uint{0}, 0, words * sizeof(cl_uint));
    // Rays per work-group (the global size is rounded up to it; the kernel skips the excess).
    const std::size_t kLocal = std::clamp<std::size_t>(ctx.info().max_work_group_size, 1, 64);
    const std::size_t global = (n + kLocal - 1) / kLocal * kLocal;
    if (stop) {
      // The batch's occupied end cells join the barrier before any ray walks (in-order queue).
      cl::Kernel ke = ctx.kernel("raytrace.cl", "raytrace_mark_ends", "-cl-fp32-correctly-rounded-divide-sqrt");
      int b = 0;
      ke.setArg(b++, origins);
      ke.setArg(b++, ends);
      ke.setArg(b++, occ);
      ke.setArg(b++, groups);
      ke.setArg(b++, static_cast<cl_uint>(gb_size - 1));
      ke.setArg(b++, static_cast<cl_uint>(per_ray ? 1u : 0u));
      ke.setArg(b++, static_cast<cl_uint>(n));
      ke.setArg(b++, grid.origin_m.x());
      ke.setArg(b++, grid.origin_m.y());
      ke.setArg(b++, grid.origin_m.z());
      ke.setArg(b++, 1.0f / grid.resolution_m);
      ke.setArg(b++, max_range_m);
      ke.setArg(b++, static_cast<cl_int>(grid.dims.x()));
      ke.setArg(b++, static_cast<cl_int>(grid.dims.y()));
      ke.setArg(b++, static_cast<cl_int>(grid.dims.z()));
      ke.setArg(b++, barrier);
      q.enqueueNDRangeKernel(ke, cl::NullRange, cl::NDRange(global), cl::NDRange(kLocal));
    }
    q.enqueueNDRangeKernel(k, cl::NullRange, cl::NDRange(global), cl::NDRange(kLocal));
    q.enqueueReadBuffer(mask, CL_TRUE, 0, words * sizeof(cl_uint), marks.data());
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

}  // namespace

void raytrace_cl(ClContext& ctx, const RayBatch& batch, std::span<const std::uint32_t> group_begin, const GridSpec& grid,
                 std::span<const CellBox> boxes, float max_range_m, std::vector<std::uint32_t>& marks) {
  const std::size_t n = batch.ray_count();
  marks.assign(mark_word_count(grid), 0u);
  if (n == 0 || boxes.empty()) return;
  try {
    const cl::Buffer origins = read_only(ctx, batch.origins_m.data(), batch.origins_m.size_bytes());
    const cl::Buffer ends = read_only(ctx, batch.endpoints_m.data(), batch.endpoints_m.size_bytes());
    const cl::Buffer occ = read_only(ctx, batch.occupied.data(), batch.occupied.size_bytes());
    raytrace_buffers(ctx, origins, ends, occ, n, group_begin, grid, boxes, max_range_m, marks);
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

namespace {

/// Draws the samples into a device buffer that pass 1 reads as its end points, with one origin per
/// component (the groups are the sample offsets): the samples never leave the device.
void samples_on_device(ClContext& ctx, const SampleRays& rays, const GridSpec& grid, std::span<const CellBox> boxes,
                       float max_range_m, std::vector<std::uint32_t>& marks, const StopBuffers* stop) {
  const SampleBatch& sb = rays.samples;
  const std::size_t n = sb.sample_count(), m = sb.component_count();
  marks.assign(mark_word_count(grid), 0u);
  if (n == 0 || boxes.empty()) return;
  std::vector<float> origins(3 * m);
  std::vector<std::uint8_t> occupied(n);
  for (std::size_t c = 0; c < m; ++c) {
    std::copy_n(rays.origins_m.data() + 3 * std::size_t{rays.origin_of[c]}, 3, origins.data() + 3 * c);
    std::fill(occupied.begin() + sb.offsets[c], occupied.begin() + sb.offsets[c + 1], rays.occupied_of[c] != 0 ? 1 : 0);
  }
  try {
    const cl::Buffer ends = detail::gmm_sample_buffer(ctx, sb);
    const cl::Buffer origin_buf = read_only(ctx, origins.data(), origins.size() * sizeof(float));
    const cl::Buffer occ = read_only(ctx, occupied.data(), occupied.size());
    raytrace_buffers(ctx, origin_buf, ends, occ, n, sb.offsets, grid, boxes, max_range_m, marks, stop);
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

}  // namespace

void raytrace_samples_cl(ClContext& ctx, const SampleRays& rays, const GridSpec& grid, std::span<const CellBox> boxes,
                         float max_range_m, std::vector<std::uint32_t>& marks) {
  samples_on_device(ctx, rays, grid, boxes, max_range_m, marks, nullptr);
}

void raytrace_samples_stopping_cl(ClContext& ctx, const SampleRays& rays, const GridSpec& grid, float max_range_m,
                                  const std::vector<std::uint32_t>& barrier, std::span<const std::uint32_t> target,
                                  std::vector<std::uint32_t>& marks) {
  const CellBox all{Eigen::Vector3i::Zero(), grid.dims};
  const StopBuffers stop{barrier, target};
  samples_on_device(ctx, rays, grid, std::span<const CellBox>(&all, 1), max_range_m, marks, &stop);
}

}  // namespace gmmx::rt
#endif
