#include "fallback/raytrace.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

// Bitwise parity with the device (kernels/raytrace.cl turns contraction off and asks for correctly
// rounded division and sqrt): no fused multiply-adds in the shared ray math.
#pragma GCC optimize("fp-contract=off")

// Per-thread mask: a plain OR (the check avoids dirtying lines that already carry the bits).
#define GMMX_RT_MARK(mask, word, bits)          \
  do {                                          \
    const gmmx_u32 gmmx_rt_bits_ = (bits);      \
    gmmx_u32& gmmx_rt_w_ = (mask)[(word)];      \
    gmmx_rt_w_ |= gmmx_rt_bits_;                \
  } while (0)
#include "kernels/raytrace.h"

namespace gmmx::fallback {

namespace {
constexpr std::size_t kRayGrain = 512;  // rays per task: a few microseconds of work, amortises scheduling
}

void raytrace_mark(const rt::RayBatch& batch, std::span<const std::uint32_t> group_begin, const rt::RayGrid& grid,
                   std::span<const rt::CellBox> boxes, float max_range_m, std::vector<std::uint32_t>& marks) {
  const std::size_t words = rt::mark_word_count(grid);
  const std::size_t n = batch.ray_count();
  marks.assign(words, 0u);
  if (n == 0 || boxes.empty()) return;
  const float inv_res = 1.0f / grid.resolution_m;
  const float gx = grid.origin_m.x(), gy = grid.origin_m.y(), gz = grid.origin_m.z();
  const int nx = grid.dims.x(), ny = grid.dims.y();
  const float* origins = batch.origins_m.data();
  const float* ends = batch.endpoints_m.data();
  const std::uint8_t* occ = batch.occupied.data();

  auto trace_range = [&](std::size_t begin, std::size_t end, std::uint32_t* mask) {
    // Group of the first ray, then advance monotonically.
    std::size_t g = 0;
    if (!group_begin.empty()) {
      g = static_cast<std::size_t>(std::upper_bound(group_begin.begin(), group_begin.end(), begin) - group_begin.begin()) - 1;
    }
    for (std::size_t i = begin; i < end; ++i) {
      std::size_t o = i;
      if (!group_begin.empty()) {
        while (group_begin[g + 1] <= i) ++g;
        o = g;
      }
      float s[3], e[3];
      int end_occ = 0;
      gmmx_rt_prepare(origins[3 * o], origins[3 * o + 1], origins[3 * o + 2], ends[3 * i], ends[3 * i + 1],
                      ends[3 * i + 2], occ[i] != 0, max_range_m, gx, gy, gz, inv_res, s, e, &end_occ);
      for (const rt::CellBox& b : boxes) {
        gmmx_rt_trace_box(s[0], s[1], s[2], e[0], e[1], e[2], end_occ, b.lo.x(), b.lo.y(), b.lo.z(), b.hi.x(),
                          b.hi.y(), b.hi.z(), nx, ny, mask);
      }
    }
  };

  if (n <= kRayGrain) {
    trace_range(0, n, marks.data());
    return;
  }
  tbb::enumerable_thread_specific<std::vector<std::uint32_t>> local([words] { return std::vector<std::uint32_t>(words, 0u); });
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kRayGrain),
                    [&](const tbb::blocked_range<std::size_t>& r) { trace_range(r.begin(), r.end(), local.local().data()); });
  // OR-reduce: commutative and associative, so the result is independent of the thread split.
  std::vector<const std::uint32_t*> parts;
  for (const auto& v : local) parts.push_back(v.data());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, words, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
    std::uint32_t* out = marks.data();
    for (const std::uint32_t* p : parts) {
#pragma omp simd
      for (std::size_t w = r.begin(); w < r.end(); ++w) out[w] |= p[w];
    }
  });
}

rt::RaytraceStats raytrace_apply(std::span<const std::uint32_t> marks, const rt::RayGrid& grid, rt::RayGridArrays arrays,
                                 const rt::LogOddsParams& params) {
  const std::size_t cells = grid.cell_count();
  const std::size_t words = std::min(marks.size(), rt::mark_word_count(grid));
  struct Counts {
    std::size_t free = 0, occ = 0;
  };
  const Counts total = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, words, 2048), Counts{},
      [&](const tbb::blocked_range<std::size_t>& r, Counts c) {
        for (std::size_t w = r.begin(); w < r.end(); ++w) {
          const std::uint32_t word = marks[w];
          if (word == 0u) continue;
          const std::size_t base = 16 * w;
          const std::size_t lim = std::min<std::size_t>(16, cells - base);
          for (std::size_t j = 0; j < lim; ++j) {
            const gmmx_u32 res = gmmx_rt_apply_cell((word >> (2 * j)) & 3u, arrays.log_odds + base + j,
                                                    arrays.observed + base + j, params.hit, params.miss,
                                                    params.clamp_min, params.clamp_max);
            c.free += res == GMMX_RT_MARK_FREE;
            c.occ += res == GMMX_RT_MARK_OCCUPIED;
          }
        }
        return c;
      },
      [](Counts a, const Counts& b) {
        a.free += b.free;
        a.occ += b.occ;
        return a;
      });
  rt::RaytraceStats st;
  st.cells_free = total.free;
  st.cells_occupied = total.occ;
  return st;
}

}  // namespace gmmx::fallback
