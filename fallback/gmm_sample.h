#pragma once
// CPU body of the GMM sampling kernel (runtime/gmm_sample.h): TBB across blocks of samples, the
// per-sample math of kernels/gmm_sample.h inside.
#include <span>

#include "runtime/gmm_sample.h"
#include "runtime/thread_budget.h"

namespace gmmx::fallback {

void gmm_sample(const rt::ThreadBudget& budget, const rt::SampleBatch& batch, std::span<float> out);

}  // namespace gmmx::fallback
