// CPU body of the GMM sampling kernel: see fallback/gmm_sample.h and kernels/gmm_sample.h.
#include "fallback/gmm_sample.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

// CMakeLists.txt compiles this file with -fno-math-errno -fno-trapping-math, so the loop over
// samples vectorises (16 samples per AVX-512 vector).
#include "kernels/gmm_sample.h"

namespace gmmx::fallback::GMMX_FALLBACK_ISA {  // one variant per ISA level (fallback/dispatch.h)

void sample_component_range(const rt::SampleBatch& batch, std::size_t m, std::uint32_t j0, std::uint32_t j1, float* out) {
  // Locals, not the batch or the factor array: the stores to out could alias those, which would
  // keep the loads inside the loop and the loop scalar.
  float f[rt::kSampleFactorStride];
  for (std::size_t i = 0; i < rt::kSampleFactorStride; ++i) f[i] = batch.factors[rt::kSampleFactorStride * m + i];
  const auto slo = static_cast<gmmx_u32>(batch.seed);
  const auto shi = static_cast<gmmx_u32>(batch.seed >> 32);
  const auto klo = static_cast<gmmx_u32>(batch.keys[m]);
  const auto khi = static_cast<gmmx_u32>(batch.keys[m] >> 32);
  const std::size_t count = j1 > j0 ? j1 - j0 : 0;
  for (std::size_t j = 0; j < count; ++j) {
    float z[3], x[3];
    gmmx_sample_normals(slo, shi, klo, khi, static_cast<gmmx_u32>(j0 + j), z);
    gmmx_sample_transform(f, z, x);
    out[3 * j + 0] = x[0];
    out[3 * j + 1] = x[1];
    out[3 * j + 2] = x[2];
  }
}

void gmm_sample(const rt::SampleBatch& batch, std::span<float> out) {
  const std::size_t M = batch.component_count();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, M, 1), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t m = r.begin(); m != r.end(); ++m) {
      const std::uint32_t begin = batch.offsets[m], end = batch.offsets[m + 1];
      sample_component_range(batch, m, 0, end - begin, out.data() + 3 * std::size_t{begin});
    }
  });
}

}  // namespace gmmx::fallback::GMMX_FALLBACK_ISA
