// Windowed EM kernel: OpenCL host code (kernels/em_step.cl). The batch's points and windows are
// uploaded once and kept with the batch. em_step: per call only the constants and the group table
// go up and the float partials of every work-group come back, reduced here in double in group
// order. em_fit's device loop: the initial constants go up once, the E-step and M-step kernels run
// per iteration on the device, and only the windows' states (each iteration, so converged windows
// leave the next launch) and their final parameters come back.
#ifdef GMMX_HAVE_OPENCL
#include <algorithm>
#include <cstring>
#include <limits>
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

/// The work-groups of the active windows: per group window, first point (window-relative), point
/// count and first partial, a window's groups consecutive; fit (if given) gets per window: window,
/// first group, group count, first partial. Returns the number of partial floats.
std::size_t group_table(const EmBatch& batch, std::span<const std::uint32_t> active, std::uint32_t B,
                        std::vector<cl_uint>& groups, std::vector<cl_uint>* fit) {
  groups.clear();
  if (fit) fit->clear();
  std::size_t partial_floats = 0;
  for (const std::uint32_t wi : active) {
    const auto& w = batch.windows[wi];
    if (fit)
      fit->insert(fit->end(), {wi, static_cast<cl_uint>(groups.size() / 4), (w.point_count + B - 1) / B,
                               static_cast<cl_uint>(partial_floats)});
    for (std::uint32_t s = 0; s < w.point_count; s += B) {
      groups.insert(groups.end(), {wi, s, std::min(B, w.point_count - s), static_cast<cl_uint>(partial_floats)});
      partial_floats += std::size_t{w.component_count} * GMMX_EM_STAT_STRIDE;
    }
  }
  if (partial_floats > 0xffffffffu) throw std::runtime_error("em_step: partials exceed 2^32 floats");
  return partial_floats;
}

/// em_step's arguments 0-11 (buffers and local arrays); the caller sets nothing else.
void set_estep_args(cl::Kernel& k, const ClEmState& st, const EmBatch& batch, const cl::Buffer& constants,
                    const cl::Buffer& groups, const cl::Buffer& partials, const cl::Buffer& ll_partials) {
  const std::size_t B = st.local_size, max_m = std::max<std::uint32_t>(1, batch.max_components());
  cl_uint a = 0;
  for (const cl::Buffer* arg : {&st.x, &st.y, &st.z, &st.windows, &st.centres, &constants, &groups, &partials, &ll_partials})
    k.setArg(a++, *arg);
  k.setArg(a++, cl::Local(B * max_m * sizeof(float)));
  k.setArg(a++, cl::Local(3 * B * sizeof(float)));
  k.setArg(a++, cl::Local(B * sizeof(float)));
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
    std::vector<cl_uint> groups;
    const std::size_t partial_floats = group_table(batch, active, B, groups, nullptr);
    const std::size_t n_groups = groups.size() / 4;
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
      set_estep_args(k, st, batch, st.constants, st.groups, st.partials, st.ll_partials);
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

void em_fit_opencl(ClContext& ctx, const EmBatch& batch, std::span<const std::uint32_t> active, int max_iter,
                   std::span<const float> constants, const EmMStepRule& rule, std::vector<double>& params,
                   std::vector<std::uint32_t>& state, std::vector<double>& mean_ll) {
  auto lock = ctx.lock();
  try {
    ClEmState& st = state_for(ctx, batch);
    const cl::Context& c = ctx.context();
    const auto& q = ctx.queue();
    cl::Kernel& estep = st.kernel;
    cl::Kernel mstep = ctx.kernel("em_step.cl", "em_fit_mstep");
    const std::uint32_t B = st.local_size;
    std::vector<std::uint32_t> running(active.begin(), active.end());
    std::vector<cl_uint> groups, fit;
    const std::size_t partial_floats = group_table(batch, running, B, groups, &fit);
    const std::size_t components = batch.component_count(), windows = batch.windows.size();
    state.assign(windows * GMMX_EM_STATE_STRIDE, 0);
    for (const std::uint32_t wi : running) state[std::size_t{wi} * GMMX_EM_STATE_STRIDE + GMMX_EM_STATE_RUNNING] = 1;
    params.assign(components * GMMX_EM_PARAM_STRIDE, 0.0);
    mean_ll.assign(windows, -std::numeric_limits<double>::infinity());
    if (groups.empty()) return;

    // Sized for the first iteration's table, the largest: later tables hold fewer windows.
    auto buffer = [&](std::size_t bytes) { return cl::Buffer(c, CL_MEM_READ_WRITE, std::max<std::size_t>(bytes, 16)); };
    cl::Buffer b_constants = buffer(constants.size_bytes()), b_groups = buffer(groups.size() * sizeof(cl_uint)),
               b_fit = buffer(fit.size() * sizeof(cl_uint)), b_partials = buffer(partial_floats * sizeof(float)),
               b_ll_partials = buffer(groups.size() / 4 * sizeof(float)), b_params = buffer(params.size() * sizeof(double)),
               b_factors = buffer(components * 6 * sizeof(double)), b_state = buffer(state.size() * sizeof(cl_uint)),
               b_ll = buffer(mean_ll.size() * sizeof(double));
    q.enqueueWriteBuffer(b_constants, CL_FALSE, 0, constants.size_bytes(), constants.data());
    q.enqueueWriteBuffer(b_state, CL_FALSE, 0, state.size() * sizeof(cl_uint), state.data());
    q.enqueueWriteBuffer(b_ll, CL_FALSE, 0, mean_ll.size() * sizeof(double), mean_ll.data());
    set_estep_args(estep, st, batch, b_constants, b_groups, b_partials, b_ll_partials);
    cl_uint a = 0;
    for (const cl::Buffer* arg : {&st.windows, &b_fit, &b_partials, &b_ll_partials, &b_constants, &b_params, &b_factors,
                                  &b_state, &b_ll})
      mstep.setArg(a++, *arg);
    const cl_uint n_fit_arg = a++, it_arg = a++;
    mstep.setArg(a++, static_cast<cl_uint>(rule.fixed_iterations ? 1 : 0));
    mstep.setArg(a++, rule.reg_covar);
    mstep.setArg(a++, std::max(rule.reg_covar, 1e-12));
    mstep.setArg(a++, rule.tol);

    // Per iteration: the E-step over the groups of the windows still running and their M-steps;
    // the windows' states come back (a few bytes) so converged windows leave the tables at once.
    bool tables_changed = true;
    for (int it = 1; it <= max_iter && !running.empty(); ++it) {
      if (tables_changed) {
        q.enqueueWriteBuffer(b_groups, CL_TRUE, 0, groups.size() * sizeof(cl_uint), groups.data());
        q.enqueueWriteBuffer(b_fit, CL_TRUE, 0, fit.size() * sizeof(cl_uint), fit.data());
        mstep.setArg(n_fit_arg, static_cast<cl_uint>(running.size()));
        tables_changed = false;
      }
      q.enqueueNDRangeKernel(estep, cl::NullRange, cl::NDRange(groups.size() / 4 * B), cl::NDRange(B));
      mstep.setArg(it_arg, static_cast<cl_uint>(it));
      // One window per work-group: the windows' M-steps spread over the compute units, and the
      // program is built for one work-group size whatever the count of windows.
      q.enqueueNDRangeKernel(mstep, cl::NullRange, cl::NDRange(running.size()), cl::NDRange(1));
      q.enqueueReadBuffer(b_state, CL_TRUE, 0, state.size() * sizeof(cl_uint), state.data());
      const auto before = running.size();
      std::erase_if(running, [&](std::uint32_t w) {
        return state[std::size_t{w} * GMMX_EM_STATE_STRIDE + GMMX_EM_STATE_RUNNING] == 0;
      });
      if (running.size() != before && !running.empty()) {
        group_table(batch, running, B, groups, &fit);
        tables_changed = true;
      }
    }
    q.enqueueReadBuffer(b_params, CL_FALSE, 0, params.size() * sizeof(double), params.data());
    q.enqueueReadBuffer(b_ll, CL_FALSE, 0, mean_ll.size() * sizeof(double), mean_ll.data());
    q.finish();
  } catch (const cl::Error& e) {
    throw_cl_error(e);
  }
}

}  // namespace gmmx::rt::detail
#endif  // GMMX_HAVE_OPENCL
