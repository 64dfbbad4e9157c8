#pragma once
// CPU body of the ray-box kernel (runtime/ray_box.h): TBB across segment blocks (inside the
// caller's TBB arena), SIMD inside.
#include <cstdint>
#include <span>

#include "runtime/ray_box_types.h"

namespace gmmx::fallback {

/// origin_of[i]: the origin index of segment i.
void ray_box(const rt::RayBoxBatch& batch, std::span<const std::uint32_t> origin_of,
             std::span<std::uint32_t> masks);

}  // namespace gmmx::fallback
