#pragma once
// GMM sampling kernel (Section IV-B: the local grid is rebuilt from samples of the map's GMMs).
//
// Draws, for each component m of a set, counts[m] = offsets[m + 1] - offsets[m] points from
// N(mu_m, Sigma_m), written to out[3 * offsets[m] ...] (xyz per point, the layout of gmmx::Points).
// The factors (mean and Cholesky factor L of Sigma, kernels/gmm_sample.h) are computed on the host in
// double by make_sample_factors. Sample j of a component is a pure function of (seed, the
// component's 64-bit stream key, j) through Random123 Philox4x32-10 and Box-Muller, so the same
// seed gives the same points on every backend (to a few ulp of libm vs. device log/cos) and every
// thread count, and the points of a component do not depend on which other components are sampled
// with it.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "pipeline/gmm.h"

namespace gmmx::rt {

class Runtime;

inline constexpr std::size_t kSampleFactorStride = 9;  ///< = GMMX_SAMPLE_FACTOR_STRIDE

struct SampleBatch {
  std::span<const float> factors;         ///< kSampleFactorStride * M: mu (3), l00 l10 l11 l20 l21 l22
  std::span<const std::uint64_t> keys;    ///< M stream keys (e.g. keyframe id << 32 | component index)
  std::span<const std::uint32_t> offsets; ///< M + 1 ascending, offsets[0] = 0, offsets[M] = N samples
  std::uint64_t seed = 0;

  std::size_t component_count() const { return keys.size(); }
  std::size_t sample_count() const { return offsets.empty() ? 0 : offsets.back(); }
};

/// Appends the factors of c to `factors` (mean, then the Cholesky factor of the covariance computed
/// in double). Throws std::invalid_argument if c is not finite or its covariance is not symmetric
/// positive definite.
void append_sample_factors(const GaussianComponent& c, std::vector<float>& factors);

/// Throws std::invalid_argument on inconsistent sizes, offsets not ascending from 0, non-finite
/// factors or more than 2^32 - 1 samples.
void validate_sample_batch(const SampleBatch& batch, std::size_t out_floats);

/// out must hold 3 * batch.sample_count() floats.
void gmm_sample(Runtime& runtime, const SampleBatch& batch, std::span<float> out);

}  // namespace gmmx::rt
