// GMM sampling kernel: input validation and backend dispatch (runtime/gmm_sample.h).
#include "runtime/gmm_sample.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "fallback/gmm_sample.h"
#include "runtime/runtime.h"

namespace gmmx::rt {

#ifdef GMMX_HAVE_OPENCL
namespace detail {
// runtime/gmm_sample_cl.cpp
void gmm_sample_opencl(ClContext& ctx, const SampleBatch& batch, std::span<float> out);
}  // namespace detail
#endif

void append_sample_factors(std::span<const float, 3> mean, std::span<const float, 6> cov, std::vector<float>& factors) {
  for (float v : cov)
    if (!std::isfinite(v)) throw std::invalid_argument("gmm_sample: non-finite covariance");
  for (float v : mean)
    if (!std::isfinite(v)) throw std::invalid_argument("gmm_sample: non-finite mean");
  // Cholesky of the symmetric covariance in double: Sigma = L L^T.
  const double a = cov[0], b = cov[1], d = cov[2], e = cov[3], f = cov[4], g = cov[5];
  const double l00s = a;
  if (!(l00s > 0.0)) throw std::invalid_argument("gmm_sample: covariance is not positive definite");
  const double l00 = std::sqrt(l00s);
  const double l10 = b / l00, l20 = d / l00;
  const double l11s = e - l10 * l10;
  if (!(l11s > 0.0)) throw std::invalid_argument("gmm_sample: covariance is not positive definite");
  const double l11 = std::sqrt(l11s);
  const double l21 = (f - l20 * l10) / l11;
  const double l22s = g - l20 * l20 - l21 * l21;
  if (!(l22s > 0.0)) throw std::invalid_argument("gmm_sample: covariance is not positive definite");
  const double l22 = std::sqrt(l22s);
  factors.insert(factors.end(), {mean[0], mean[1], mean[2], static_cast<float>(l00), static_cast<float>(l10),
                                 static_cast<float>(l11), static_cast<float>(l20), static_cast<float>(l21),
                                 static_cast<float>(l22)});
}

void validate_sample_batch(const SampleBatch& batch, std::size_t out_floats) {
  const std::size_t M = batch.component_count();
  if (batch.factors.size() != kSampleFactorStride * M)
    throw std::invalid_argument("gmm_sample: " + std::to_string(batch.factors.size()) + " factor floats for " +
                                std::to_string(M) + " components (need " + std::to_string(kSampleFactorStride) + " each)");
  if (batch.offsets.size() != M + 1)
    throw std::invalid_argument("gmm_sample: offsets must hold components + 1 = " + std::to_string(M + 1) + " entries");
  if (batch.offsets[0] != 0) throw std::invalid_argument("gmm_sample: offsets[0] must be 0");
  for (std::size_t m = 0; m < M; ++m)
    if (batch.offsets[m + 1] < batch.offsets[m]) throw std::invalid_argument("gmm_sample: offsets are not ascending");
  for (float v : batch.factors)
    if (!std::isfinite(v)) throw std::invalid_argument("gmm_sample: non-finite factor");
  if (out_floats != 3 * batch.sample_count())
    throw std::invalid_argument("gmm_sample: output holds " + std::to_string(out_floats) + " floats, need 3 * " +
                                std::to_string(batch.sample_count()));
}

void gmm_sample(Runtime& runtime, const SampleBatch& batch, std::span<float> out) {
  validate_sample_batch(batch, out.size());
  if (batch.sample_count() == 0) return;
  runtime.dispatch(
      "gmm_sample",
      [&](ClContext& ctx) {
#ifdef GMMX_HAVE_OPENCL
        detail::gmm_sample_opencl(ctx, batch, out);
#else
        (void)ctx;
        throw std::runtime_error("built without OpenCL");
#endif
      },
      [&](const ThreadBudget& budget) { budget.run([&] { fallback::gmm_sample(batch, out); }); });
}

}  // namespace gmmx::rt
