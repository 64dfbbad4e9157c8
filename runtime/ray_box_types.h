#pragma once
// Contract types of the ray-box kernel (runtime/ray_box.h), shared with its CPU body.
#include <cstddef>
#include <cstdint>
#include <span>

namespace gmmx::rt {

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

}  // namespace gmmx::rt
