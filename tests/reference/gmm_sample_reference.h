#pragma once
// Reference for the GMM sampling kernel: the same Philox4x32-10 streams and uniforms as
// kernels/gmm_sample.h, then Box-Muller and x = mu + L z in double with Eigen's Cholesky (LLT).
#include <cstdint>

#include <Eigen/Core>

#include "pipeline/gmm.h"

namespace gmmx::reference {

/// Samples 0 .. count-1 of the component with stream key `key` for `seed`, 3 x count, double.
Eigen::Matrix3Xd sample_component(const GaussianComponent& c, std::uint64_t seed, std::uint64_t key, std::uint32_t count);

}  // namespace gmmx::reference
