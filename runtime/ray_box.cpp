// Ray-box kernel: input validation and backend dispatch (runtime/ray_box.h).
#include "runtime/ray_box.h"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "fallback/ray_box.h"
#include "runtime/runtime.h"

namespace gmmx::rt {

#ifdef GMMX_HAVE_OPENCL
namespace detail {
// runtime/ray_box_cl.cpp
void ray_box_opencl(ClContext& ctx, const RayBoxBatch& batch, std::span<const std::uint32_t> origin_of,
                    std::span<std::uint32_t> masks);
}  // namespace detail
#endif

namespace {
void check_finite(std::span<const float> v, const char* what) {
  for (float x : v)
    if (!std::isfinite(x)) throw std::invalid_argument(std::string("ray_box: non-finite ") + what);
}
}  // namespace

void validate_ray_box(const RayBoxBatch& batch, std::size_t mask_count) {
  if (batch.origins_m.size() % 3 || batch.endpoints_m.size() % 3)
    throw std::invalid_argument("ray_box: origins and endpoints must hold 3 floats per point");
  if (batch.boxes_m.size() % 6) throw std::invalid_argument("ray_box: boxes must hold 6 floats each");
  const std::size_t N = batch.segment_count(), G = batch.origin_count(), B = batch.box_count();
  if (N > 0xffffffffu) throw std::invalid_argument("ray_box: more than 2^32 - 1 segments");
  if (B > kMaxRayBoxes) throw std::invalid_argument("ray_box: " + std::to_string(B) + " boxes, at most " + std::to_string(kMaxRayBoxes));
  if (mask_count != N) throw std::invalid_argument("ray_box: masks must hold one entry per segment");
  if (batch.group_begin.empty()) {
    if (N > 0 && G != 1 && G != N)
      throw std::invalid_argument("ray_box: without group offsets there must be 1 origin or one per segment");
  } else {
    if (batch.group_begin.size() != G + 1) throw std::invalid_argument("ray_box: group offsets must hold origins + 1 entries");
    if (batch.group_begin.front() != 0 || batch.group_begin.back() != N)
      throw std::invalid_argument("ray_box: group offsets must run from 0 to the segment count");
    for (std::size_t g = 0; g < G; ++g)
      if (batch.group_begin[g + 1] < batch.group_begin[g]) throw std::invalid_argument("ray_box: group offsets not ascending");
  }
  check_finite(batch.origins_m, "origin");
  check_finite(batch.endpoints_m, "endpoint");
  check_finite(batch.boxes_m, "box");
  for (std::size_t k = 0; k < B; ++k)
    for (int a = 0; a < 3; ++a)
      if (batch.boxes_m[6 * k + std::size_t(a)] > batch.boxes_m[6 * k + 3 + std::size_t(a)])
        throw std::invalid_argument("ray_box: box " + std::to_string(k) + " has min > max");
}

void ray_box(Runtime& runtime, const RayBoxBatch& batch, std::span<std::uint32_t> masks) {
  validate_ray_box(batch, masks.size());
  const std::size_t N = batch.segment_count(), G = batch.origin_count();
  if (N == 0) return;
  std::vector<std::uint32_t> origin_of(N, 0);
  if (!batch.group_begin.empty()) {
    for (std::size_t g = 0; g < G; ++g)
      for (std::uint32_t i = batch.group_begin[g]; i < batch.group_begin[g + 1]; ++i) origin_of[i] = static_cast<std::uint32_t>(g);
  } else if (G == N) {
    for (std::size_t i = 0; i < N; ++i) origin_of[i] = static_cast<std::uint32_t>(i);
  }
  runtime.dispatch(
      "ray_box",
      [&](ClContext& ctx) {
#ifdef GMMX_HAVE_OPENCL
        detail::ray_box_opencl(ctx, batch, origin_of, masks);
#else
        (void)ctx;
        throw std::runtime_error("built without OpenCL");
#endif
      },
      [&](const ThreadBudget& budget) { budget.run([&] { fallback::ray_box(batch, origin_of, masks); }); });
}

}  // namespace gmmx::rt
