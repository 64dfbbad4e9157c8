// Windowed EM kernel: input validation and backend dispatch (runtime/em_step.h).
#include "runtime/em_step.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <stdexcept>
#include <string>

#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

#include "fallback/em_step.h"

namespace gmmx::rt {

#ifdef GMMX_HAVE_OPENCL
class ClContext;
namespace detail {
// runtime/em_step_cl.cpp
void em_step_opencl(ClContext& ctx, const EmBatch& batch, std::span<const float> constants,
                    std::span<const std::uint32_t> active, EmStatistics& out);
// runtime/em_step_cl.cpp: em_fit's device loop; params (GMMX_EM_PARAM_STRIDE per component), state
// (GMMX_EM_STATE_STRIDE per window) and mean_ll (per window) hold the active windows' results.
void em_fit_opencl(ClContext& ctx, const EmBatch& batch, std::span<const std::uint32_t> active, int max_iter,
                   std::span<const float> constants, const EmMStepRule& rule, std::vector<double>& params,
                   std::vector<std::uint32_t>& state, std::vector<double>& mean_ll);
}  // namespace detail
#endif

std::size_t EmBatch::component_count() const {
  std::size_t n = 0;
  for (const auto& w : windows) n = std::max<std::size_t>(n, std::size_t{w.component_offset} + w.component_count);
  return n;
}

std::uint32_t EmBatch::max_components() const {
  std::uint32_t m = 0;
  for (const auto& w : windows) m = std::max(m, w.component_count);
  return m;
}

void validate_em_batch(const EmBatch& batch) {
  const std::size_t n = batch.x.size();
  if (batch.y.size() != n || batch.z.size() != n)
    throw std::invalid_argument("em_step: x, y, z arrays differ in size");
  if (n > 0xffffffffu) throw std::invalid_argument("em_step: more than 2^32 - 1 points in one batch");
  for (std::size_t i = 0; i < batch.windows.size(); ++i) {
    const auto& w = batch.windows[i];
    const std::string where = "em_step: window " + std::to_string(i) + ": ";
    if (std::size_t{w.point_offset} + w.point_count > n) throw std::invalid_argument(where + "points out of range");
    if (w.point_count > 0 && w.component_count == 0)
      throw std::invalid_argument(where + "has points but no components");
    if (!std::isfinite(w.centre[0]) || !std::isfinite(w.centre[1]) || !std::isfinite(w.centre[2]))
      throw std::invalid_argument(where + "non-finite centre");
  }
}

namespace {

void check_constants_finite(const EmWindow& win, std::span<const float> constants) {
  for (std::size_t k = std::size_t{win.component_offset} * GMMX_EM_CONST_STRIDE;
       k < (std::size_t{win.component_offset} + win.component_count) * GMMX_EM_CONST_STRIDE; ++k)
    if (!std::isfinite(constants[k]))
      throw std::invalid_argument("em_step: non-finite constant for component " +
                                  std::to_string(k / GMMX_EM_CONST_STRIDE));
}

void check_constants_size(std::size_t components, std::span<const float> constants) {
  if (constants.size() != components * GMMX_EM_CONST_STRIDE)
    throw std::invalid_argument("em_step: constants hold " + std::to_string(constants.size()) + " floats, expected " +
                                std::to_string(components * GMMX_EM_CONST_STRIDE));
}

}  // namespace

void em_step(Runtime& runtime, const EmBatch& batch, std::span<const float> constants,
             std::span<const std::uint32_t> active, EmStatistics& out) {
  validate_em_batch(batch);
  const std::size_t components = batch.component_count();
  check_constants_size(components, constants);
  std::vector<char> seen(batch.windows.size(), 0);
  for (const std::uint32_t w : active) {
    if (w >= batch.windows.size())
      throw std::invalid_argument("em_step: active window " + std::to_string(w) + " does not exist");
    if (seen[w]++) throw std::invalid_argument("em_step: active window " + std::to_string(w) + " listed twice");
    check_constants_finite(batch.windows[w], constants);
  }
  out.component.resize(components * GMMX_EM_STAT_STRIDE, 0.0);
  out.log_likelihood.resize(batch.windows.size(), 0.0);
  if (active.empty()) return;

  runtime.dispatch(
      "em_step",
      [&](ClContext& ctx) {
#ifdef GMMX_HAVE_OPENCL
        detail::em_step_opencl(ctx, batch, constants, active, out);
#else
        (void)ctx;
        throw std::runtime_error("built without OpenCL");
#endif
      },
      [&](const ThreadBudget& budget) {
        fallback::EmStepArgs args{batch.x.data(),
                                  batch.y.data(),
                                  batch.z.data(),
                                  batch.windows.data(),
                                  constants.data(),
                                  active.data(),
                                  active.size(),
                                  out.component.data(),
                                  out.log_likelihood.data()};
        budget.run([&] { fallback::em_step(args); });
      });
}

EmCpuWindows::EmCpuWindows(const EmBatch& batch)
    : batch_(batch), components_((validate_em_batch(batch), batch.component_count())) {}

void EmCpuWindows::prepare(EmStatistics& out) const {
  out.component.resize(components_ * GMMX_EM_STAT_STRIDE, 0.0);
  out.log_likelihood.resize(batch_.windows.size(), 0.0);
}

std::size_t EmCpuWindows::scratch_size(std::uint32_t w) const { return fallback::em_window_scratch_size(batch_.windows.at(w)); }

void EmCpuWindows::step(std::uint32_t w, std::span<const float> constants, EmStatistics& out,
                        std::span<double> scratch, bool parallel_chunks) const {
  if (w >= batch_.windows.size()) throw std::invalid_argument("em_step: window " + std::to_string(w) + " does not exist");
  check_constants_size(components_, constants);
  check_constants_finite(batch_.windows[w], constants);
  if (out.component.size() != components_ * GMMX_EM_STAT_STRIDE || out.log_likelihood.size() != batch_.windows.size())
    throw std::invalid_argument("em_step: statistics not prepared for this batch");
  const fallback::EmStepArgs args{batch_.x.data(), batch_.y.data(), batch_.z.data(), batch_.windows.data(), constants.data(),
                                  nullptr, 0, out.component.data(), out.log_likelihood.data()};
  fallback::em_step_window(args, w, scratch, parallel_chunks);
}

namespace {

/// em_fit's CPU body: one task per window from a queue, largest windows first, taken by one worker
/// per thread of the budget; which thread runs a window changes nothing in its result.
void em_fit_cpu_tasks(Runtime& runtime, const EmBatch& batch, std::vector<std::uint32_t>& active, int max_iter,
                      std::span<const float> constants, const EmWindowSteps& steps) {
  const EmCpuWindows cpu(batch);
  EmStatistics stats;
  cpu.prepare(stats);
  std::stable_sort(active.begin(), active.end(), [&](std::uint32_t a, std::uint32_t b) {
    const auto& wa = batch.windows[a];
    const auto& wb = batch.windows[b];
    return std::uint64_t{wa.point_count} * wa.component_count > std::uint64_t{wb.point_count} * wb.component_count;
  });
  std::atomic<std::size_t> next{0};
  // While windows wait in the queue every thread has its own and runs its point chunks itself; once
  // the queue is empty, idle threads share the remaining windows' chunks (nested parallel_for).
  auto run_window = [&](std::uint32_t w) {
    steps.initialise(w);
    std::vector<double> scratch(cpu.scratch_size(w));
    for (int it = 1; it <= max_iter; ++it) {
      steps.prepare(w);
      cpu.step(w, constants, stats, scratch, next.load(std::memory_order_relaxed) >= active.size());
      if (!steps.m_step(w, it, stats)) break;
    }
  };
  auto worker = [&] {
    for (std::size_t i = next.fetch_add(1); i < active.size(); i = next.fetch_add(1)) run_window(active[i]);
  };
  // One "em_step" profile sample per fit (initialisations and host M-steps included).
  ScopedTimer step_timer(&runtime.profiler(), "em_step");
  runtime.threads().run([&] {
    tbb::task_group workers;
    for (int t = 0; t < runtime.threads().threads(); ++t) workers.run(worker);
    workers.wait();
  });
}

/// em_fit's batched body: every window initialised in parallel, then one em_step launch per
/// iteration for the windows still running.
void em_fit_batched(Runtime& runtime, const EmBatch& batch, std::vector<std::uint32_t>& active, int max_iter,
                    std::span<const float> constants, const EmWindowSteps& steps) {
  {
    ScopedTimer timer(&runtime.profiler(), "fit.init");
    runtime.threads().run(
        [&] { tbb::parallel_for(std::size_t{0}, active.size(), [&](std::size_t i) { steps.initialise(active[i]); }); });
  }
  ScopedTimer em_timer(&runtime.profiler(), "fit.em");
  EmStatistics stats;
  for (int it = 1; it <= max_iter && !active.empty(); ++it) {
    for (const std::uint32_t w : active) steps.prepare(w);
    em_step(runtime, batch, constants, active, stats);
    std::vector<std::uint32_t> still;
    for (const std::uint32_t w : active)
      if (steps.m_step(w, it, stats)) still.push_back(w);
    active.swap(still);
  }
}

/// em_fit's device loop: every window initialised in parallel and prepared once on the host, then
/// the whole loop on the device; each window's result goes to device.finish. If the device fails,
/// the runtime falls back and the CPU body runs the host steps from the start.
void em_fit_device(Runtime& runtime, const EmBatch& batch, std::vector<std::uint32_t>& active, int max_iter,
                   std::span<const float> constants, const EmWindowSteps& steps, const EmDeviceLoop& device) {
  {
    ScopedTimer timer(&runtime.profiler(), "fit.init");
    runtime.threads().run([&] {
      tbb::parallel_for(std::size_t{0}, active.size(), [&](std::size_t i) {
        steps.initialise(active[i]);
        steps.prepare(active[i]);
      });
    });
  }
  ScopedTimer em_timer(&runtime.profiler(), "fit.em");
  std::vector<double> params, mean_ll;
  std::vector<std::uint32_t> state;
  bool on_device = false;
  runtime.dispatch(
      "em_fit",
      [&](ClContext& ctx) {
#ifdef GMMX_HAVE_OPENCL
        detail::em_fit_opencl(ctx, batch, active, max_iter, constants, device.rule, params, state, mean_ll);
        on_device = true;
#else
        (void)ctx;
        throw std::runtime_error("built without OpenCL");
#endif
      },
      [&](const ThreadBudget&) { em_fit_cpu_tasks(runtime, batch, active, max_iter, constants, steps); });
  if (!on_device) return;
  for (const std::uint32_t w : active) {
    const auto& win = batch.windows[w];
    const std::uint32_t* st = state.data() + std::size_t{w} * GMMX_EM_STATE_STRIDE;
    EmWindowResult r;
    r.iterations = static_cast<int>(st[GMMX_EM_STATE_ITERATIONS]);
    r.converged = st[GMMX_EM_STATE_CONVERGED] != 0;
    r.mean_log_likelihood = mean_ll[w];
    r.parameters = std::span<const double>(params).subspan(std::size_t{win.component_offset} * GMMX_EM_PARAM_STRIDE,
                                                           std::size_t{win.component_count} * GMMX_EM_PARAM_STRIDE);
    device.finish(w, r);
  }
}

}  // namespace

void em_fit(Runtime& runtime, const EmBatch& batch, std::span<const std::uint32_t> windows, int max_iter,
            std::span<const float> constants, const EmWindowSteps& steps, const EmDeviceLoop* device) {
  validate_em_batch(batch);
  if (max_iter < 1) throw std::invalid_argument("em_fit: max_iter must be >= 1");
  std::vector<std::uint32_t> active(windows.begin(), windows.end());
  std::vector<char> seen(batch.windows.size(), 0);
  for (const std::uint32_t w : active) {
    if (w >= batch.windows.size() || batch.windows[w].point_count == 0)
      throw std::invalid_argument("em_fit: window " + std::to_string(w) + " does not exist or has no points");
    if (seen[w]++) throw std::invalid_argument("em_fit: window " + std::to_string(w) + " listed twice");
  }
  if (runtime.backend() == BackendKind::Cpu) {
    ScopedTimer em_timer(&runtime.profiler(), "fit.em");
    em_fit_cpu_tasks(runtime, batch, active, max_iter, constants, steps);
  } else if (const auto info = runtime.device(); device && info && info->fp64) {
    em_fit_device(runtime, batch, active, max_iter, constants, steps, *device);
  } else {
    em_fit_batched(runtime, batch, active, max_iter, constants, steps);
  }
}

}  // namespace gmmx::rt
