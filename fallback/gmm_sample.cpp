// CPU body of the GMM sampling kernel: see fallback/gmm_sample.h and kernels/gmm_sample.h.
#include "fallback/gmm_sample.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "kernels/gmm_sample.h"

namespace gmmx::fallback {

void gmm_sample(const rt::ThreadBudget& budget, const rt::SampleBatch& batch, std::span<float> out) {
  const std::size_t M = batch.component_count();
  const auto seed_lo = static_cast<gmmx_u32>(batch.seed);
  const auto seed_hi = static_cast<gmmx_u32>(batch.seed >> 32);
  budget.run([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, M, 1), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t m = r.begin(); m != r.end(); ++m) {
        const float* f = batch.factors.data() + rt::kSampleFactorStride * m;
        const auto klo = static_cast<gmmx_u32>(batch.keys[m]);
        const auto khi = static_cast<gmmx_u32>(batch.keys[m] >> 32);
        const std::uint32_t begin = batch.offsets[m], end = batch.offsets[m + 1];
        float* o = out.data() + 3 * std::size_t{begin};
#pragma omp simd
        for (std::uint32_t j = 0; j < end - begin; ++j) {
          float z[3], x[3];
          gmmx_sample_normals(seed_lo, seed_hi, klo, khi, j, z);
          gmmx_sample_transform(f, z, x);
          o[3 * j + 0] = x[0];
          o[3 * j + 1] = x[1];
          o[3 * j + 2] = x[2];
        }
      }
    });
  });
}

}  // namespace gmmx::fallback
