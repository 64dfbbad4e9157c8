#pragma once
// Sampling GMMs for the reconstruction of occupancy (Section IV-B, Fig. 4c): pipeline-facing helpers
// over the gmm_sample kernel (runtime/gmm_sample.h).
//
// Counts: a mixture fitted on N points is resampled with about N points (sample_ratio 1), split over
// its components in proportion to weight * support, by largest-remainder apportionment so the
// counts sum to exactly the requested total. Over several mixtures (the keyframes of a submap) the
// mass of component m of mixture g is pi_m * N_g: each keyframe gets samples in proportion to the
// points it was fitted on.
//
// Determinism: the stream key of component m of a mixture is (stream << 32) | m, so with the
// keyframe-derived stream (keyframe_stream) a component's samples depend only on the seed, the
// keyframe and the component, never on the rest of the submap or the backend.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "pipeline/gmm.h"
#include "pipeline/types.h"
#include "runtime/gmm_sample.h"

namespace gmmx {

namespace rt {
class Runtime;
}

/// Largest-remainder (Hamilton) apportionment of `total` over non-negative masses: count_m =
/// floor(total * mass_m / sum) plus one for the largest remainders (ties to the lower index) until
/// the counts sum to total. All-zero masses give all-zero counts (and total must then be 0, else
/// std::invalid_argument). Throws std::invalid_argument on negative or non-finite masses.
std::vector<std::uint32_t> apportion(std::span<const double> masses, std::size_t total);

/// Counts for one mixture: apportion(weight_m, total).
std::vector<std::uint32_t> support_proportional_counts(const Gmm& gmm, std::size_t total);

/// Stream id of a keyframe's occupied (free = false) or free mixture: 2 id + free.
inline std::uint64_t keyframe_stream(std::uint64_t keyframe_id, bool free) { return 2 * keyframe_id + (free ? 1u : 0u); }

/// One mixture to sample, with its stream id.
struct SampleSource {
  const Gmm* gmm = nullptr;
  std::uint64_t stream = 0;
};

/// The samples of several mixtures: points of source s are columns [offsets[s], offsets[s + 1]).
struct SampleSet {
  Points points;
  std::vector<std::uint32_t> offsets;  ///< sources + 1
};

/// The sampling kernel's inputs for counts[s][m] samples of component m of source s (components
/// with a zero count left out), and where each planned component and source lands in the output.
struct SamplePlan {
  std::vector<float> factors;                 ///< rt::kSampleFactorStride per planned component
  std::vector<std::uint64_t> keys;            ///< (stream << 32) | m
  std::vector<std::uint32_t> offsets;         ///< planned components + 1
  std::vector<std::uint32_t> source_of;       ///< per planned component: its source
  std::vector<std::uint32_t> source_offsets;  ///< sources + 1: samples of source s are [so[s], so[s + 1])

  rt::SampleBatch batch(std::uint64_t seed) const { return rt::SampleBatch{factors, keys, offsets, seed}; }
};

/// Throws std::invalid_argument on a count vector per source missing or of the wrong size, a null
/// mixture, a non-finite or non-positive-definite component with samples, or over 2^32 - 1 samples.
SamplePlan plan_samples(std::span<const SampleSource> sources, std::span<const std::vector<std::uint32_t>> counts);

/// Draws `total` samples from one mixture (counts by support_proportional_counts).
Points sample_gmm(rt::Runtime& runtime, const Gmm& gmm, std::size_t total, std::uint64_t seed, std::uint64_t stream = 0);

/// Draws from several mixtures in one kernel call, component m of source s getting
/// apportion(pi_m N_s over all components of all sources, total). total = 0 means "resample each
/// mixture with as many points as it was fitted on" (sum of N_s, times sample_ratio).
SampleSet sample_gmms(rt::Runtime& runtime, std::span<const SampleSource> sources, std::size_t total, std::uint64_t seed,
                      double sample_ratio = 1.0);

/// Draws explicitly given per-component counts (counts[s][m]) from several mixtures.
SampleSet sample_gmms_with_counts(rt::Runtime& runtime, std::span<const SampleSource> sources,
                                  std::span<const std::vector<std::uint32_t>> counts, std::uint64_t seed);

}  // namespace gmmx
