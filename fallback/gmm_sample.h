#pragma once
// CPU body of the GMM sampling kernel (runtime/gmm_sample.h): TBB across blocks of samples, the
// per-sample math of kernels/gmm_sample.h inside.
#include <cstddef>
#include <cstdint>
#include <span>

#include "runtime/gmm_sample_types.h"

namespace gmmx::fallback {

/// Runs inside the caller's TBB arena (the runtime's ThreadBudget).
void gmm_sample(const rt::SampleBatch& batch, std::span<float> out);

/// Samples [j0, j1) of component m of the batch into out (3 floats each), serially: the loop
/// gmm_sample runs per component, for callers that consume samples in chunks (the fused
/// sample-and-trace of fallback/raytrace.cpp). Same points, bit for bit.
void sample_component_range(const rt::SampleBatch& batch, std::size_t m, std::uint32_t j0, std::uint32_t j1, float* out);

}  // namespace gmmx::fallback
