#include "pipeline/map/entropy_grid.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>

#include "pipeline/map/scan_rays.h"
#include "runtime/runtime.h"

namespace gmmx {

namespace {

// The entropy sum is kept in fixed point, 2^-32 nats per unit: integer addition is associative, so
// the incremental sum equals the from-scratch one exactly, whatever the update order. A cell term is
// at most ln 2 (< 2^32 units) and a grid has < 2^31 cells, so the sum fits in int64. The rounding,
// under 2^-33 nats per cell, is far below any entropy difference the evaluation reads.
constexpr double kUnitsPerNat = 4294967296.0;  // 2^32

std::int64_t to_units(double nats) { return static_cast<std::int64_t>(std::llround(nats * kUnitsPerNat)); }

LocalGridConfig grid_config(const EntropyGridConfig& c) {
  LocalGridConfig g;
  g.resolution_m = c.resolution_m;
  return g;
}

}  // namespace

double EntropyGrid::cell_entropy_nats(float log_odds) {
  // H(p) = -[p ln p + (1 - p) ln(1 - p)] with p = sigmoid(l); in terms of l, stable for large |l|:
  // H = ln(1 + e^-|l|) + |l| e^-|l| / (1 + e^-|l|).
  const double a = std::abs(static_cast<double>(log_odds));
  const double e = std::exp(-a);
  return std::log1p(e) + a * e / (1.0 + e);
}

EntropyGrid::EntropyGrid(const EntropyGridConfig& config)
    : config_(config), grid_(LocalGrid::covering(config.bounds, grid_config(config), config.sensor)) {
  entropy_units_ = static_cast<std::int64_t>(grid_.spec().cell_count()) * to_units(std::log(2.0));
  entropy_nats_ = static_cast<double>(entropy_units_) / kUnitsPerNat;
}

double EntropyGrid::max_entropy_nats() const {
  return static_cast<double>(grid_.spec().cell_count()) * std::log(2.0);
}

double EntropyGrid::explored_volume_m3() const {
  const double r = static_cast<double>(grid_.spec().resolution_m);
  return static_cast<double>(known_cells_) * r * r * r;
}

double EntropyGrid::recompute_entropy_nats() const {
  std::int64_t sum = 0;
  const auto lo = grid_.log_odds();
  const auto ob = grid_.observed();
  const std::int64_t unknown_term = to_units(std::log(2.0));
  for (std::size_t i = 0; i < lo.size(); ++i) sum += ob[i] ? to_units(cell_entropy_nats(lo[i])) : unknown_term;
  return static_cast<double>(sum) / kUnitsPerNat;
}

void EntropyGrid::insert_scan(rt::Runtime& runtime, const Frame& frame) {
  const ScanRays rays = scan_rays(frame, config_.sensor.r_max());
  insert_rays(runtime, rays.batch());
}

void EntropyGrid::insert_rays(rt::Runtime& runtime, const rt::RayBatch& rays) {
  rt::RaytraceOptions opt;
  opt.max_range_m = config_.sensor.r_max();
  rt::raytrace_mark(runtime, rays, grid_.ray_grid(), opt, marks_);
  // Pass 2 here rather than in the kernel: each update also swaps the cell's entropy term.
  const rt::LogOddsParams& p = grid_.log_odds_params();
  auto lo = grid_.log_odds();
  auto ob = grid_.observed();
  const std::int64_t unknown_term = to_units(std::log(2.0));
  const std::size_t cells = lo.size();
  for (std::size_t w = 0; w < marks_.size(); ++w) {
    const std::uint32_t word = marks_[w];
    if (word == 0) continue;
    for (std::size_t j = 0; j < 16; ++j) {
      const std::uint32_t m = (word >> (2 * j)) & 3u;
      const std::size_t i = 16 * w + j;
      if (m == 0 || i >= cells) continue;
      const bool was_known = ob[i] != 0;
      const std::int64_t before = was_known ? to_units(cell_entropy_nats(lo[i])) : unknown_term;
      const float old = was_known ? lo[i] : 0.0f;
      const float v = std::clamp(old + ((m & rt::kMarkOccupied) ? p.hit : p.miss), p.clamp_min, p.clamp_max);
      lo[i] = v;
      ob[i] = 1;
      if (!was_known) ++known_cells_;
      entropy_units_ += to_units(cell_entropy_nats(v)) - before;
    }
  }
  entropy_nats_ = static_cast<double>(entropy_units_) / kUnitsPerNat;
}

}  // namespace gmmx
