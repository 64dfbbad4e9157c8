#include "runtime/raytrace.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "fallback/raytrace.h"
#include "runtime/runtime.h"

namespace gmmx::rt {

// runtime/raytrace_cl.cpp (built with OpenCL only; without it, the device lambdas that call them are
// never invoked, so never emitted).
void raytrace_cl(ClContext& ctx, const RayBatch& batch, std::span<const std::uint32_t> group_begin, const GridSpec& grid,
                 std::span<const CellBox> boxes, float max_range_m, std::vector<std::uint32_t>& marks);
/// Pass 1 for rays made of GMM samples, the samples drawn into a device buffer that the trace reads.
void raytrace_samples_cl(ClContext& ctx, const SampleRays& rays, const GridSpec& grid, std::span<const CellBox> boxes,
                         float max_range_m, std::vector<std::uint32_t>& marks);
/// The same with stopping walks (fallback::raytrace_mark_samples_stopping's contract).
void raytrace_samples_stopping_cl(ClContext& ctx, const SampleRays& rays, const GridSpec& grid, float max_range_m,
                                  const std::vector<std::uint32_t>& barrier, std::span<const std::uint32_t> target,
                                  std::vector<std::uint32_t>& marks);

LogOddsParams LogOddsParams::from_probabilities(double p_hit, double p_miss, double p_clamp_min, double p_clamp_max) {
  const bool ok = std::isfinite(p_hit) && std::isfinite(p_miss) && std::isfinite(p_clamp_min) &&
                  std::isfinite(p_clamp_max) && p_clamp_min > 0.0 && p_clamp_min <= p_miss && p_miss < 0.5 &&
                  p_hit > 0.5 && p_hit <= p_clamp_max && p_clamp_max < 1.0;
  if (!ok) {
    throw std::invalid_argument("LogOddsParams: need 0 < p_clamp_min <= p_miss < 0.5 < p_hit <= p_clamp_max < 1, got p_hit=" +
                                std::to_string(p_hit) + " p_miss=" + std::to_string(p_miss) + " p_clamp_min=" +
                                std::to_string(p_clamp_min) + " p_clamp_max=" + std::to_string(p_clamp_max));
  }
  auto logit = [](double p) { return static_cast<float>(std::log(p / (1.0 - p))); };
  return LogOddsParams{logit(p_hit), logit(p_miss), logit(p_clamp_min), logit(p_clamp_max)};
}

namespace {

/// No NaN or Inf: an exponent field of all ones. An integer OR over the bits, which vectorises
/// (a loop of std::isfinite with an early exit does not).
bool all_finite(std::span<const float> v) {
  std::uint32_t bad = 0;
  for (float x : v) {
    const auto bits = std::bit_cast<std::uint32_t>(x);
    bad |= (bits & 0x7f800000u) == 0x7f800000u ? 1u : 0u;
  }
  return bad == 0;
}

}  // namespace

void validate_raytrace(const RayBatch& batch, const GridSpec& grid, const RaytraceOptions& options) {
  if (!(grid.resolution_m > 0.0f) || !std::isfinite(grid.resolution_m)) {
    throw std::invalid_argument("raytrace: grid resolution must be finite and > 0, got " + std::to_string(grid.resolution_m));
  }
  if ((grid.dims.array() < 1).any()) throw std::invalid_argument("raytrace: grid dims must be >= 1 per axis");
  if (grid.cell_count() > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
    throw std::invalid_argument("raytrace: grid has more than 2^31 - 1 cells");
  }
  if (!grid.origin_m.allFinite()) throw std::invalid_argument("raytrace: grid origin is not finite");
  if (batch.endpoints_m.size() % 3 != 0 || batch.origins_m.size() % 3 != 0) {
    throw std::invalid_argument("raytrace: origins_m and endpoints_m must hold 3 floats per point");
  }
  const std::size_t n = batch.ray_count(), g = batch.origin_count();
  if (batch.occupied.size() != n) {
    throw std::invalid_argument("raytrace: occupied has " + std::to_string(batch.occupied.size()) + " flags for " +
                                std::to_string(n) + " rays");
  }
  if (n > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
    throw std::invalid_argument("raytrace: more than 2^31 - 1 rays in one batch");
  }
  if (n > 0 && g == 0) throw std::invalid_argument("raytrace: rays without an origin");
  if (batch.group_begin.empty()) {
    if (n > 0 && g != 1 && g != n) {
      throw std::invalid_argument("raytrace: without group_begin there must be 1 origin or one per ray (got " +
                                  std::to_string(g) + " origins for " + std::to_string(n) + " rays)");
    }
  } else {
    const auto& gb = batch.group_begin;
    if (gb.size() != g + 1 || gb.front() != 0 || gb.back() != n) {
      throw std::invalid_argument("raytrace: group_begin must have origins + 1 offsets from 0 to the ray count");
    }
    if (!std::is_sorted(gb.begin(), gb.end())) throw std::invalid_argument("raytrace: group_begin is not ascending");
  }
  if (!all_finite(batch.origins_m)) throw std::invalid_argument("raytrace: non-finite sensor origin");
  if (!all_finite(batch.endpoints_m)) throw std::invalid_argument("raytrace: non-finite end point");
  if (options.boxes.size() > kMaxRaytraceBoxes) {
    throw std::invalid_argument("raytrace: at most " + std::to_string(kMaxRaytraceBoxes) + " target boxes, got " +
                                std::to_string(options.boxes.size()));
  }
  if (!std::isfinite(options.max_range_m)) throw std::invalid_argument("raytrace: max_range_m is not finite");
}

namespace {

struct Prepared {
  std::vector<CellBox> boxes;                // clipped to the grid, non-empty
  std::vector<std::uint32_t> group_storage;  // {0, N} for one origin
  std::span<const std::uint32_t> group_begin;
};

std::vector<CellBox> clipped_boxes(const GridSpec& grid, const RaytraceOptions& options) {
  std::vector<CellBox> boxes;
  if (options.boxes.empty()) {
    boxes.push_back(grid.whole());
  } else {
    for (const CellBox& b : options.boxes) {
      CellBox c{b.lo.cwiseMax(0), b.hi.cwiseMin(grid.dims)};
      if (!c.empty()) boxes.push_back(c);
    }
  }
  return boxes;
}

void validate_insert(const GridSpec& grid, RayGridArrays arrays, const LogOddsParams& params) {
  if (grid.cell_count() > 0 && (arrays.log_odds == nullptr || arrays.observed == nullptr)) {
    throw std::invalid_argument("raytrace_insert: null log-odds or observed array");
  }
  if (!(params.clamp_min <= 0.0f && params.clamp_max >= 0.0f && params.clamp_min < params.clamp_max) ||
      !std::isfinite(params.hit) || !std::isfinite(params.miss)) {
    throw std::invalid_argument("raytrace_insert: log-odds clamps must satisfy clamp_min <= 0 <= clamp_max, finite increments");
  }
}

/// Both bits of every cell in the boxes, in the marks' layout; empty when one box is the whole grid.
std::vector<std::uint32_t> target_mask(const GridSpec& grid, std::span<const CellBox> boxes) {
  if (boxes.size() == 1 && boxes[0].lo == Eigen::Vector3i::Zero() && boxes[0].hi == grid.dims) return {};
  std::vector<std::uint32_t> target(mark_word_count(grid), 0u);
  const int nx = grid.dims.x(), ny = grid.dims.y();
  for (const CellBox& b : boxes)
    for (int z = b.lo.z(); z < b.hi.z(); ++z)
      for (int y = b.lo.y(); y < b.hi.y(); ++y)
        for (int x = b.lo.x(); x < b.hi.x(); ++x) {
          const auto lin = static_cast<std::uint32_t>(x + nx * (y + ny * z));
          target[lin >> 4] |= 3u << (2u * (lin & 15u));
        }
  return target;
}

/// The grid's occupied cells (observed, log-odds > 0) as occupied bits in the marks' layout.
std::vector<std::uint32_t> occupied_mask(const GridSpec& grid, const RayGridArrays& arrays) {
  const std::size_t cells = grid.cell_count();
  std::vector<std::uint32_t> mask(mark_word_count(grid), 0u);
  for (std::size_t i = 0; i < cells; ++i)
    if (arrays.observed[i] != 0 && arrays.log_odds[i] > 0.0f) mask[i >> 4] |= 2u << (2u * (i & 15u));
  return mask;
}

Prepared prepare(const RayBatch& batch, const GridSpec& grid, const RaytraceOptions& options) {
  validate_raytrace(batch, grid, options);
  Prepared p;
  p.boxes = clipped_boxes(grid, options);
  const std::size_t n = batch.ray_count();
  if (!batch.group_begin.empty()) {
    p.group_begin = batch.group_begin;
  } else if (batch.origin_count() == 1 && n != 1) {
    p.group_storage = {0u, static_cast<std::uint32_t>(n)};
    p.group_begin = p.group_storage;
  }  // else one origin per ray: empty group_begin
  return p;
}

/// Pass 1 by mark_cl(ctx, marks) on the device or mark_cpu(marks) on the CPU, then pass 2 on the
/// host, where the grid lives (kernels/raytrace.cl). The apply cannot throw, so a device failure
/// never leaves a half-applied batch behind.
template <class MarkCl, class MarkCpu>
RaytraceStats mark_and_apply(Runtime& runtime, const char* kernel, const GridSpec& grid, RayGridArrays arrays,
                             const LogOddsParams& params, std::vector<std::uint32_t>& marks, MarkCl&& mark_cl,
                             MarkCpu&& mark_cpu) {
  RaytraceStats stats;
  runtime.dispatch(
      kernel,
      [&](ClContext& ctx) {
#ifdef GMMX_HAVE_OPENCL
        mark_cl(ctx, marks);
        runtime.threads().run([&] { stats = fallback::raytrace_apply(marks, grid, arrays, params); });
#else
        (void)ctx;
        (void)mark_cl;
        throw std::runtime_error("built without OpenCL");
#endif
      },
      [&](const ThreadBudget& budget) {
        budget.run([&] {
          mark_cpu(marks);
          stats = fallback::raytrace_apply(marks, grid, arrays, params);
        });
      });
  return stats;
}

}  // namespace

void raytrace_mark(Runtime& runtime, const RayBatch& batch, const GridSpec& grid, const RaytraceOptions& options,
                   std::vector<std::uint32_t>& marks) {
  const Prepared p = prepare(batch, grid, options);
  runtime.dispatch(
      "raytrace",
      [&](ClContext& ctx) {
#ifdef GMMX_HAVE_OPENCL
        raytrace_cl(ctx, batch, p.group_begin, grid, p.boxes, options.max_range_m, marks);
#else
        (void)ctx;
        throw std::runtime_error("built without OpenCL");
#endif
      },
      [&](const ThreadBudget& budget) {
        budget.run([&] { fallback::raytrace_mark(batch, p.group_begin, grid, p.boxes, options.max_range_m, marks); });
      });
}

RaytraceStats raytrace_insert(Runtime& runtime, const RayBatch& batch, const GridSpec& grid, RayGridArrays arrays,
                              const LogOddsParams& params, const RaytraceOptions& options) {
  std::vector<std::uint32_t> marks;
  return raytrace_insert(runtime, batch, grid, arrays, params, options, marks);
}

RaytraceStats raytrace_insert(Runtime& runtime, const RayBatch& batch, const GridSpec& grid, RayGridArrays arrays,
                              const LogOddsParams& params, const RaytraceOptions& options,
                              std::vector<std::uint32_t>& marks_out) {
  validate_insert(grid, arrays, params);
  const Prepared p = prepare(batch, grid, options);
  RaytraceStats stats = mark_and_apply(
      runtime, "raytrace", grid, arrays, params, marks_out,
      [&](ClContext& ctx, std::vector<std::uint32_t>& marks) {
        raytrace_cl(ctx, batch, p.group_begin, grid, p.boxes, options.max_range_m, marks);
      },
      [&](std::vector<std::uint32_t>& marks) {
        fallback::raytrace_mark(batch, p.group_begin, grid, p.boxes, options.max_range_m, marks);
      });
  stats.rays = batch.ray_count();
  return stats;
}

RaytraceStats raytrace_insert_samples(Runtime& runtime, const SampleRays& rays, const GridSpec& grid, RayGridArrays arrays,
                                      const LogOddsParams& params, const RaytraceOptions& options) {
  validate_insert(grid, arrays, params);
  const SampleBatch& sb = rays.samples;
  const std::size_t n = sb.sample_count(), m = sb.component_count();
  validate_sample_batch(sb, 3 * n);
  if (rays.origins_m.size() % 3 != 0) throw std::invalid_argument("raytrace_insert_samples: origins_m must hold 3 floats per origin");
  if (rays.origin_of.size() != m || rays.occupied_of.size() != m) {
    throw std::invalid_argument("raytrace_insert_samples: origin_of and occupied_of need one entry per component");
  }
  for (std::uint32_t o : rays.origin_of) {
    if (o >= rays.origins_m.size() / 3) throw std::invalid_argument("raytrace_insert_samples: origin index out of range");
  }
  if (n > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
    throw std::invalid_argument("raytrace_insert_samples: more than 2^31 - 1 rays in one batch");
  }
  // The grid, origin and option checks of validate_raytrace (the end points are not drawn yet; they
  // are finite because the validated factors are).
  RayBatch shape;
  shape.origins_m = rays.origins_m;
  validate_raytrace(shape, grid, options);
  const std::vector<CellBox> boxes = clipped_boxes(grid, options);
  if (options.free_stops_at_occupied && boxes.empty()) {  // nothing to mark: the walks would be wasted
    RaytraceStats none;
    none.rays = n;
    return none;
  }
  const std::vector<std::uint32_t> target = options.free_stops_at_occupied ? target_mask(grid, boxes) : std::vector<std::uint32_t>{};
  std::vector<std::uint32_t> marks_scratch;
  RaytraceStats stats = mark_and_apply(
      runtime, "raytrace_samples", grid, arrays, params, marks_scratch,
      [&](ClContext& ctx, std::vector<std::uint32_t>& marks) {
        if (options.free_stops_at_occupied)
          raytrace_samples_stopping_cl(ctx, rays, grid, options.max_range_m, occupied_mask(grid, arrays), target, marks);
        else
          raytrace_samples_cl(ctx, rays, grid, boxes, options.max_range_m, marks);
      },
      [&](std::vector<std::uint32_t>& marks) {
        if (options.free_stops_at_occupied)
          fallback::raytrace_mark_samples_stopping(rays, grid, options.max_range_m, occupied_mask(grid, arrays), target,
                                                   marks);
        else
          fallback::raytrace_mark_samples(rays, grid, boxes, options.max_range_m, marks);
      });
  stats.rays = n;
  return stats;
}

}  // namespace gmmx::rt
