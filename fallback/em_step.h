#pragma once
// CPU body of the windowed EM kernel (runtime/em_step.h states the contract). SIMD across points
// (AVX-512/AVX2 through #pragma omp simd, with vectorisable exp/log), components in an inner loop;
// TBB across fixed point chunks of every active window; float partials per 256-point block, double
// per chunk, chunks reduced in order: the result does not depend on the thread count.
#include <cstddef>
#include <cstdint>
#include <span>

#include "runtime/em_step_types.h"

namespace gmmx::fallback {

struct EmStepArgs {
  const float* x;
  const float* y;
  const float* z;
  const rt::EmWindow* windows;
  const float* constants;            ///< GMMX_EM_CONST_STRIDE per component
  const std::uint32_t* active;       ///< window indices
  std::size_t active_count;
  double* component_stats;           ///< GMMX_EM_STAT_STRIDE per component (written for active windows)
  double* window_log_likelihood;     ///< one per window (written for active windows)
};

/// Points per parallel chunk: fixed, so the partition (and the rounding) is the same whatever the
/// number of threads.
inline constexpr std::uint32_t kEmChunkPoints = 512;

/// Runs inside the caller's TBB arena (the runtime's ThreadBudget).
void em_step(const EmStepArgs& args);

/// Doubles of scratch em_step_window needs for window w (its chunks' partials).
std::size_t em_window_scratch_size(const rt::EmWindow& w);

/// em_step for the single window args.windows[window] (args.active is not read): the same chunk
/// partition, arithmetic and reduction order, so its statistics are bit-identical to em_step's.
/// Chunks run in a nested tbb::parallel_for (parallel_chunks) or one after the other on the calling
/// thread; the result is the same. Writes only that window's statistics and log-likelihood, so
/// calls for different windows may run concurrently (each with its own scratch).
void em_step_window(const EmStepArgs& args, std::uint32_t window, std::span<double> scratch,
                    bool parallel_chunks = true);

}  // namespace gmmx::fallback
