#pragma once
// Contract types of the batched ray-tracing kernel (runtime/raytrace.h states the semantics), shared
// with its CPU body.
#include <cstddef>
#include <cstdint>
#include <span>

#include "runtime/gmm_sample_types.h"
#include "runtime/grid_types.h"

namespace gmmx::rt {

/// The most target boxes one call accepts (recenter produces at most 3).
inline constexpr std::size_t kMaxRaytraceBoxes = 8;

/// 2-bit per-cell marks of pass 1.
inline constexpr std::uint8_t kMarkFree = 1;
inline constexpr std::uint8_t kMarkOccupied = 2;

/// A batch of rays. Spans must stay valid for the call.
struct RayBatch {
  std::span<const float> origins_m;          ///< 3 * G floats: xyz of each sensor origin, world
  std::span<const float> endpoints_m;        ///< 3 * N floats: xyz of each end point, world
  std::span<const std::uint8_t> occupied;    ///< N flags: nonzero = occupied sample, 0 = free sample
  /// G + 1 ascending offsets, group_begin[0] = 0, group_begin[G] = N: rays [group_begin[g],
  /// group_begin[g + 1]) start at origin g. Empty: G must be 1 (one origin for every ray) or N (one
  /// origin per ray).
  std::span<const std::uint32_t> group_begin;

  std::size_t ray_count() const { return endpoints_m.size() / 3; }
  std::size_t origin_count() const { return origins_m.size() / 3; }
};

/// Rays made of GMM samples (the reconstruction's, Sec. IV-B): sample j of component m of `samples`
/// (runtime/gmm_sample.h) is the end point of a ray from origin origin_of[m], an occupied sample iff
/// occupied_of[m] != 0. Equivalent to gmm_sample into a buffer and a RayBatch with group_begin =
/// samples.offsets and one origin per component; the CPU draws and traces in one pass, never
/// storing the samples.
struct SampleRays {
  SampleBatch samples;
  std::span<const float> origins_m;           ///< 3 floats per origin, world
  std::span<const std::uint32_t> origin_of;   ///< per component: index into origins_m / 3
  std::span<const std::uint8_t> occupied_of;  ///< per component: nonzero = occupied samples
};

/// Log-odds increments and clamps of the inverse sensor model (all in log-odds units).
struct LogOddsParams {
  float hit = 0.84729785f;        ///< logit(0.7), OctoMap's prob_hit
  float miss = -0.4054651f;       ///< logit(0.4), OctoMap's prob_miss
  float clamp_min = -2.000028f;   ///< logit(0.1192), OctoMap's clamping_thres_min
  float clamp_max = 3.5110307f;   ///< logit(0.971), OctoMap's clamping_thres_max

  /// From probabilities; throws std::invalid_argument unless 0 < clamp_min <= miss < 0.5 < hit <=
  /// clamp_max < 1.
  static LogOddsParams from_probabilities(double p_hit, double p_miss, double p_clamp_min, double p_clamp_max);
};

/// The log-odds arrays updated by raytrace_insert (cell_count() entries each, grid layout).
struct RayGridArrays {
  float* log_odds = nullptr;           ///< meaningful where observed != 0
  std::uint8_t* observed = nullptr;    ///< 0 = unknown; set to 1 by any update
};

struct RaytraceStats {
  std::size_t rays = 0;            ///< rays in the batch
  std::size_t cells_free = 0;      ///< cells updated with a miss
  std::size_t cells_occupied = 0;  ///< cells updated with a hit
};

/// Words of the pass-1 mask for a grid: ceil(cell_count / 16).
inline std::size_t mark_word_count(const GridSpec& grid) { return (grid.cell_count() + 15) / 16; }
/// The 2-bit mark of cell `linear` in a pass-1 mask.
inline std::uint8_t mark_of(std::span<const std::uint32_t> marks, std::size_t linear) {
  return static_cast<std::uint8_t>((marks[linear >> 4] >> (2 * (linear & 15))) & 3u);
}

}  // namespace gmmx::rt
