#pragma once
// Ray-box intersection kernel (Section IV-B: which map components' rays, keyframe origin -> mean,
// pass through the novel boxes of a recenter). Slab method on closed boxes, exact for axis-parallel
// segments, segments starting inside a box and zero-length segments (kernels/ray_box.h).

#include <cstddef>
#include <cstdint>
#include <span>

namespace gmmx::rt {

class Runtime;

/// The most boxes one call takes: one bit of a uint32 mask each.
inline constexpr std::size_t kMaxRayBoxes = 32;

struct RayBoxBatch {
  std::span<const float> origins_m;          ///< 3 * G: segment start points (sensor origins), world
  std::span<const float> endpoints_m;        ///< 3 * N: segment end points, world
  /// G + 1 ascending offsets: segments [group_begin[g], group_begin[g + 1]) start at origin g.
  /// Empty: G must be 1 (one origin for all) or N (one per segment).
  std::span<const std::uint32_t> group_begin;
  std::span<const float> boxes_m;            ///< 6 * B: min xyz, max xyz of each box (B <= kMaxRayBoxes)

  std::size_t segment_count() const { return endpoints_m.size() / 3; }
  std::size_t origin_count() const { return origins_m.size() / 3; }
  std::size_t box_count() const { return boxes_m.size() / 6; }
};

/// Throws std::invalid_argument on inconsistent sizes, bad group offsets, NaN/Inf coordinates,
/// boxes with min > max, more than kMaxRayBoxes boxes or more than 2^32 - 1 segments.
void validate_ray_box(const RayBoxBatch& batch, std::size_t mask_count);

/// masks[i] bit k = segment i meets box k. masks must hold segment_count() entries.
void ray_box(Runtime& runtime, const RayBoxBatch& batch, std::span<std::uint32_t> masks);

}  // namespace gmmx::rt
