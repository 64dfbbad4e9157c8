// CPU body of the ray-box kernel: see fallback/ray_box.h and kernels/ray_box.h.
#include "fallback/ray_box.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "kernels/ray_box.h"

namespace gmmx::fallback::GMMX_FALLBACK_ISA {  // one variant per ISA level (fallback/dispatch.h)

void ray_box(const rt::RayBoxBatch& batch, std::span<const std::uint32_t> origin_of,
             std::span<std::uint32_t> masks) {
  const std::size_t N = batch.segment_count();
  const auto B = static_cast<gmmx_u32>(batch.box_count());
  const float* o = batch.origins_m.data();
  const float* e = batch.endpoints_m.data();
  const float* boxes = batch.boxes_m.data();
  const auto body = [&](std::size_t begin, std::size_t end) {
#pragma omp simd
    for (std::size_t i = begin; i < end; ++i) {
      const std::size_t g = origin_of[i];
      masks[i] = gmmx_segment_box_mask(o[3 * g], o[3 * g + 1], o[3 * g + 2], e[3 * i], e[3 * i + 1], e[3 * i + 2], boxes, B);
    }
  };
  if (N < 4096) {  // a submap query is ~10k segments: below this a task costs more than it saves
    body(0, N);
    return;
  }
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, N, 1024),
                    [&](const tbb::blocked_range<std::size_t>& r) { body(r.begin(), r.end()); });
}

}  // namespace gmmx::fallback::GMMX_FALLBACK_ISA
