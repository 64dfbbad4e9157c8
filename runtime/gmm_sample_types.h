#pragma once
// Contract types of the GMM sampling kernel (runtime/gmm_sample.h), shared with its CPU body.
#include <cstddef>
#include <cstdint>
#include <span>

namespace gmmx::rt {

inline constexpr std::size_t kSampleFactorStride = 9;  ///< = GMMX_SAMPLE_FACTOR_STRIDE

struct SampleBatch {
  std::span<const float> factors;         ///< kSampleFactorStride * M: mu (3), l00 l10 l11 l20 l21 l22
  std::span<const std::uint64_t> keys;    ///< M stream keys (e.g. keyframe id << 32 | component index)
  std::span<const std::uint32_t> offsets; ///< M + 1 ascending, offsets[0] = 0, offsets[M] = N samples
  std::uint64_t seed = 0;

  std::size_t component_count() const { return keys.size(); }
  std::size_t sample_count() const { return offsets.empty() ? 0 : offsets.back(); }
};

}  // namespace gmmx::rt
