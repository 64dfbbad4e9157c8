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

#include "runtime/gmm_sample_types.h"

namespace gmmx::rt {

class Runtime;

/// Appends the factors of N(mean, cov) to `factors` (mean, then the Cholesky factor of the
/// covariance computed in double); cov is the upper triangle xx, xy, xz, yy, yz, zz (the layout of
/// GaussianComponent). Throws std::invalid_argument if either is not finite or the covariance is not
/// symmetric positive definite.
void append_sample_factors(std::span<const float, 3> mean, std::span<const float, 6> cov, std::vector<float>& factors);

/// Throws std::invalid_argument on inconsistent sizes, offsets not ascending from 0, non-finite
/// factors or more than 2^32 - 1 samples.
void validate_sample_batch(const SampleBatch& batch, std::size_t out_floats);

/// out must hold 3 * batch.sample_count() floats.
void gmm_sample(Runtime& runtime, const SampleBatch& batch, std::span<float> out);

}  // namespace gmmx::rt
