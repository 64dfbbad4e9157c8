#pragma once
// The windowed EM kernel (Section IV-A): ONE launch evaluates, for every active window of a batch
// (both the occupied and the free GMM of a scan), the responsibilities of Eq. (1) with a
// max-shifted log-sum-exp, the sufficient statistics of Eqs. (2)-(4) and the log-likelihood.
//
// Layout and units (kernels/em_step.h has the per-element math and the exact field order):
//   - points: structure of arrays x[], y[], z[] (float32, m, any frame) of all windows back to back;
//   - window w: points [point_offset, +point_count), components [component_offset, +component_count)
//     and a centre (float32, m) subtracted from its points inside the kernel: component means and
//     the statistics are in that window-local frame;
//   - constants: GMMX_EM_CONST_STRIDE floats per component (mean, precision Cholesky factor, log
//     normaliser), computed by the caller in double once per iteration;
//   - statistics: GMMX_EM_STAT_STRIDE doubles per component (sum r, sum r d, sum r d d^T with
//     d = x_local - mean), and the per-window sum of log p(x) over its points.
//
// Accuracy: responsibilities in float32; partial sums in float32 over blocks of at most 256 points,
// reduced in double in a fixed order, so results do not depend on the thread count or work-group
// scheduling (deterministic on each backend).
//
// em_fit runs the EM loop of a batch to convergence. On the CPU each window's loop is one task with
// the caller's host steps (EmCpuWindows: the same computation one window at a time, bit-identical).
// On an OpenCL device with fp64, given the M-step as data (EmDeviceLoop), the whole loop runs on the
// device (kernels/em_step.cl em_step, em_fit_mstep) and only each window's final parameters
// and iteration count come back; otherwise one em_step launch per iteration and host M-steps.

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include "kernels/em_step.h"
#include "runtime/em_step_types.h"
#include "runtime/runtime.h"

namespace gmmx::rt {

/// The points and windows of one fit. Built once; the OpenCL backend uploads it on first use and
/// keeps the device copy in device_state until the batch is destroyed or invalidate() is called.
struct EmBatch {
  std::vector<float> x, y, z;      ///< SoA points, m
  std::vector<EmWindow> windows;

  std::size_t point_count() const { return x.size(); }
  /// Sum of component_count over windows (the constants/statistics arrays hold this many).
  std::size_t component_count() const;
  /// Largest component_count of any window.
  std::uint32_t max_components() const;
  /// Call after editing x/y/z/windows of a batch that was already used.
  void invalidate() const { device_state.reset(); }

  mutable std::shared_ptr<void> device_state;  ///< backend-private (runtime/em_step_cl.cpp)
};

struct EmStatistics {
  /// GMMX_EM_STAT_STRIDE per component, in window order (see kernels/em_step.h).
  std::vector<double> component;
  /// Per window: sum over its points of log sum_m pi_m N(x | mu_m, Sigma_m) (nats).
  std::vector<double> log_likelihood;
};

/// Validates the batch (offsets inside the arrays, windows not overlapping their component ranges,
/// finite constants); throws std::invalid_argument naming the problem. Cheap: O(windows).
void validate_em_batch(const EmBatch& batch);

/// One E-step + sufficient statistics for the windows listed in active (indices into
/// batch.windows, each at most once). constants.size() == batch.component_count() * 10. out is
/// resized on first use; entries of inactive windows are left as they were. A window with
/// point_count 0 gives zero statistics.
void em_step(Runtime& runtime, const EmBatch& batch, std::span<const float> constants,
             std::span<const std::uint32_t> active, EmStatistics& out);

/// The host side of each window's EM, supplied by the caller (pipeline/mapping/em_fit.cpp). Each
/// call concerns one window; calls for different windows may run concurrently.
struct EmWindowSteps {
  /// Sets window w's initial parameters (before its first iteration).
  std::function<void(std::uint32_t w)> initialise;
  /// Writes window w's kernel constants into the array em_fit was given.
  std::function<void(std::uint32_t w)> prepare;
  /// The M-step of window w after iteration `iteration` (from 1) from its statistics; false once
  /// the window has converged.
  std::function<bool(std::uint32_t w, int iteration, const EmStatistics& stats)> m_step;
};

/// The M-step and convergence test of the host steps, as data, for em_fit's device loop: Eqs.
/// (2)-(4) from the statistics about the E-step's float means, nk = max(0, sum r) + 10 eps
/// (GMMX_EM_NK_EPSILON), reg_covar added to the covariance diagonal, a covariance whose Cholesky
/// factorisation fails or whose diagonal is below floor = max(reg_covar, 1e-12) clamped to
/// eigenvalues >= floor; weights nk / sum nk; converged once the mean log-likelihood per point
/// changes by less than tol (never when fixed_iterations). The CPU body runs the host steps, which
/// must implement the same M-step: the two agree within float tolerances.
struct EmMStepRule {
  double reg_covar = 1e-6;
  double tol = 1e-3;
  bool fixed_iterations = false;
};

/// One window's result of the device loop.
struct EmWindowResult {
  int iterations = 0;                ///< M-steps done
  bool converged = false;
  double mean_log_likelihood = 0.0;  ///< of the last E-step, nats per point
  std::span<const double> parameters;  ///< GMMX_EM_PARAM_STRIDE per component (kernels/em_step.h), window-local
};

/// What a backend needs to run the whole loop itself: the M-step, and where each window's result
/// goes (instead of m_step; finish is called once per window, possibly concurrently).
struct EmDeviceLoop {
  EmMStepRule rule;
  std::function<void(std::uint32_t w, const EmWindowResult& result)> finish;
};

/// Fits the listed windows of the batch (each at most once, with points) to convergence: for each,
/// initialise, then up to max_iter times prepare, E-step and statistics (em_step), m_step, until
/// m_step returns false. constants is the array prepare writes (batch.component_count() *
/// GMMX_EM_CONST_STRIDE floats). The statistics are the same on every schedule:
/// - CPU: each window's initialisation and whole EM loop is one task (EmCpuWindows), largest
///   windows first from a shared queue, so there is no barrier per iteration and a converged
///   window frees its thread at once;
/// - OpenCL with device (and fp64): the windows are initialised in parallel and prepared once;
///   then E-steps, M-steps (device->rule) and convergence tests run on the device until every
///   window has converged or done max_iter, and device->finish receives each window's result;
///   m_step is not called. If the device fails, the CPU body runs the host steps from initialise;
/// - OpenCL otherwise: the windows are initialised in parallel, then one em_step launch per
///   iteration covers every window still running.
void em_fit(Runtime& runtime, const EmBatch& batch, std::span<const std::uint32_t> windows, int max_iter,
            std::span<const float> constants, const EmWindowSteps& steps, const EmDeviceLoop* device = nullptr);

/// The CPU fallback of em_step one window at a time, for running each window's whole EM loop as one
/// parallel task (em_fit on the CPU backend). The statistics are bit-identical to em_step's on the
/// CPU (same chunks, arithmetic and reduction order).
class EmCpuWindows {
 public:
  /// Validates the batch (validate_em_batch); the batch must outlive this object.
  explicit EmCpuWindows(const EmBatch& batch);
  /// Sizes out for the batch (as em_step does on first use).
  void prepare(EmStatistics& out) const;
  /// Doubles of scratch window w needs.
  std::size_t scratch_size(std::uint32_t w) const;
  /// E-step and statistics of window w: writes its entries of out (prepared) and nothing else.
  /// Throws std::invalid_argument on a non-finite constant of the window, as em_step. Call inside
  /// the runtime's ThreadBudget (runtime.threads().run); its point chunks run in a nested
  /// parallel_for (parallel_chunks; else on the calling thread, with the same result); calls for
  /// different windows may run concurrently, each with its own scratch.
  void step(std::uint32_t w, std::span<const float> constants, EmStatistics& out, std::span<double> scratch,
            bool parallel_chunks = true) const;

 private:
  const EmBatch& batch_;
  std::size_t components_;
};

}  // namespace gmmx::rt
