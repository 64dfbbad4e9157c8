#pragma once
// Ray-box intersection kernel (Section IV-B: which map components' rays, keyframe origin -> mean,
// pass through the novel boxes of a recenter). Slab method on closed boxes, exact for axis-parallel
// segments, segments starting inside a box and zero-length segments (kernels/ray_box.h).

#include <cstddef>
#include <cstdint>
#include <span>

#include "runtime/ray_box_types.h"

namespace gmmx::rt {

class Runtime;

/// Throws std::invalid_argument on inconsistent sizes, bad group offsets, NaN/Inf coordinates,
/// boxes with min > max, more than kMaxRayBoxes boxes or more than 2^32 - 1 segments.
void validate_ray_box(const RayBoxBatch& batch, std::size_t mask_count);

/// masks[i] bit k = segment i meets box k. masks must hold segment_count() entries.
void ray_box(Runtime& runtime, const RayBoxBatch& batch, std::span<std::uint32_t> masks);

}  // namespace gmmx::rt
