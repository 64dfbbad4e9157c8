#include "runtime/raytrace.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "fallback/raytrace.h"
#include "runtime/runtime.h"

namespace gmmx::rt {

#ifdef GMMX_HAVE_OPENCL
// runtime/raytrace_cl.cpp
void raytrace_cl(ClContext& ctx, const RayBatch& batch, std::span<const std::uint32_t> group_begin, const RayGrid& grid,
                 std::span<const CellBox> boxes, float max_range_m, std::vector<std::uint32_t>& marks);
#endif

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

void validate_raytrace(const RayBatch& batch, const RayGrid& grid, const RaytraceOptions& options) {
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
  for (float v : batch.origins_m) {
    if (!std::isfinite(v)) throw std::invalid_argument("raytrace: non-finite sensor origin");
  }
  for (float v : batch.endpoints_m) {
    if (!std::isfinite(v)) throw std::invalid_argument("raytrace: non-finite end point");
  }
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

Prepared prepare(const RayBatch& batch, const RayGrid& grid, const RaytraceOptions& options) {
  validate_raytrace(batch, grid, options);
  Prepared p;
  if (options.boxes.empty()) {
    p.boxes.push_back(grid.whole());
  } else {
    for (const CellBox& b : options.boxes) {
      CellBox c{b.lo.cwiseMax(0), b.hi.cwiseMin(grid.dims)};
      if (!c.empty()) p.boxes.push_back(c);
    }
  }
  const std::size_t n = batch.ray_count();
  if (!batch.group_begin.empty()) {
    p.group_begin = batch.group_begin;
  } else if (batch.origin_count() == 1 && n != 1) {
    p.group_storage = {0u, static_cast<std::uint32_t>(n)};
    p.group_begin = p.group_storage;
  }  // else one origin per ray: empty group_begin
  return p;
}

}  // namespace

void raytrace_mark(Runtime& runtime, const RayBatch& batch, const RayGrid& grid, const RaytraceOptions& options,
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

RaytraceStats raytrace_insert(Runtime& runtime, const RayBatch& batch, const RayGrid& grid, RayGridArrays arrays,
                              const LogOddsParams& params, const RaytraceOptions& options) {
  if (grid.cell_count() > 0 && (arrays.log_odds == nullptr || arrays.observed == nullptr)) {
    throw std::invalid_argument("raytrace_insert: null log-odds or observed array");
  }
  if (!(params.clamp_min <= 0.0f && params.clamp_max >= 0.0f && params.clamp_min < params.clamp_max) ||
      !std::isfinite(params.hit) || !std::isfinite(params.miss)) {
    throw std::invalid_argument("raytrace_insert: log-odds clamps must satisfy clamp_min <= 0 <= clamp_max, finite increments");
  }
  const Prepared p = prepare(batch, grid, options);
  RaytraceStats stats;
  std::vector<std::uint32_t> marks;
  runtime.dispatch(
      "raytrace",
      [&](ClContext& ctx) {
#ifdef GMMX_HAVE_OPENCL
        // Pass 1 on the device; pass 2 on the host, where the grid lives (kernels/raytrace.cl). The
        // apply cannot throw, so a device failure never leaves a half-applied batch behind.
        raytrace_cl(ctx, batch, p.group_begin, grid, p.boxes, options.max_range_m, marks);
        runtime.threads().run([&] { stats = fallback::raytrace_apply(marks, grid, arrays, params); });
#else
        (void)ctx;
        throw std::runtime_error("built without OpenCL");
#endif
      },
      [&](const ThreadBudget& budget) {
        budget.run([&] {
          fallback::raytrace_mark(batch, p.group_begin, grid, p.boxes, options.max_range_m, marks);
          stats = fallback::raytrace_apply(marks, grid, arrays, params);
        });
      });
  stats.rays = batch.ray_count();
  return stats;
}

}  // namespace gmmx::rt
