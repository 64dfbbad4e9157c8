#include "pipeline/map/entropy_grid.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>

#include "pipeline/map/scan_rays.h"
#include "runtime/runtime.h"

// The ray preparation below must round exactly as the kernel's (kernels/raytrace.h gmmx_rt_prepare,
// built without contraction), so no fused multiply-adds here either.
#pragma GCC optimize("fp-contract=off")

namespace gmmx {

namespace {

// The entropy sum is kept in fixed point, 2^-32 nats per unit: integer addition is associative, so
// the incremental sum equals the from-scratch one exactly, whatever the update order. Only known
// cells are summed, as their difference from ln 2 (at most ln 2, < 2^32 units, each), so the int64
// holds up to 2^31 known cells; unknown cells are the analytic cells x ln 2 in double. The rounding,
// under 2^-33 nats per cell, is far below any entropy difference the evaluation reads.
constexpr double kUnitsPerNat = 4294967296.0;  // 2^32
// Largest dense window one batch is traced through (cells): 2 bits each, 16 MiB of marks. A batch
// whose window is larger (scans far apart in one batch) is traced one origin group at a time.
constexpr std::size_t kMaxWindowCells = std::size_t{1} << 26;

std::int64_t to_units(double nats) { return static_cast<std::int64_t>(std::llround(nats * kUnitsPerNat)); }
const std::int64_t kUnknownUnits = to_units(std::log(2.0));

bool is_known(float l) { return l == l; }  // NaN: unknown

}  // namespace

double EntropyGrid::cell_entropy_nats(float log_odds) {
  // H(p) = -[p ln p + (1 - p) ln(1 - p)] with p = sigmoid(l); in terms of l, stable for large |l|:
  // H = ln(1 + e^-|l|) + |l| e^-|l| / (1 + e^-|l|).
  const double a = std::abs(static_cast<double>(log_odds));
  const double e = std::exp(-a);
  return std::log1p(e) + a * e / (1.0 + e);
}

std::int64_t EntropyGrid::entropy_units(float log_odds) {
  // Log-odds are sums of the same two increments between the clamps: a few hundred distinct values
  // recur, so a direct-mapped cache of the exact term replaces nearly every exp/log1p pair.
  std::uint32_t bits;
  std::memcpy(&bits, &log_odds, sizeof bits);
  UnitsCacheEntry& e = units_cache_[(bits * 2654435761u) >> (32 - kUnitsCacheLog2)];
  if (e.bits != bits || !e.valid) e = {bits, true, to_units(cell_entropy_nats(log_odds))};
  return e.units;
}

GridView DenseCells::view() const {
  return GridView{spec, log_odds.data(), observed.data(), occupied_threshold_log_odds};
}

EntropyGrid::EntropyGrid(const EntropyGridConfig& config)
    : config_(config), cells_(std::numeric_limits<float>::quiet_NaN(), config.memory_limit_bytes) {
  config_.sensor.validate();
  params_ = config_.sensor.log_odds_params();
  const float res = config_.resolution_m;
  if (!(res > 0.0f) || !std::isfinite(res)) {
    throw std::invalid_argument("EntropyGridConfig: resolution_m must be finite and > 0, got " + std::to_string(res));
  }
  const Box& b = config_.bounds;
  if (!b.min.allFinite() || !b.max.allFinite() || b.empty()) {
    throw std::invalid_argument("EntropyGridConfig: bounds must be finite and non-empty");
  }
  const Eigen::Vector3i lo = lattice_key(b.min, res);
  Eigen::Vector3i hi;
  for (int a = 0; a < 3; ++a) {
    hi[a] = static_cast<int>(std::ceil(static_cast<double>(b.max[a]) / static_cast<double>(res)));
    hi[a] = std::max(hi[a], lo[a] + 1);
  }
  origin_key_ = lo;
  spec_.dims = hi - lo;
  spec_.resolution_m = res;
  spec_.origin_m = res * lo.cast<float>();
  cell_count_ = static_cast<std::uint64_t>(spec_.dims.x()) * static_cast<std::uint64_t>(spec_.dims.y()) *
                static_cast<std::uint64_t>(spec_.dims.z());
  entropy_nats_ = max_entropy_nats();
}

double EntropyGrid::max_entropy_nats() const { return static_cast<double>(cell_count_) * std::log(2.0); }

double EntropyGrid::explored_volume_m3() const {
  const double r = static_cast<double>(spec_.resolution_m);
  return static_cast<double>(known_cells_) * r * r * r;
}

double EntropyGrid::recompute_entropy_nats() const {
  std::int64_t sum = 0;
  cells_.for_each_block([&](const Eigen::Vector3i&, const Cells::Block& blk) {
    for (const float l : blk.cells) {
      if (is_known(l)) sum += to_units(cell_entropy_nats(l)) - kUnknownUnits;
    }
  });
  return max_entropy_nats() + static_cast<double>(sum) / kUnitsPerNat;
}

std::optional<float> EntropyGrid::log_odds(const Eigen::Vector3i& key) const {
  const Eigen::Vector3i c = key - origin_key_;
  if (!spec_.in_bounds(c.x(), c.y(), c.z())) return std::nullopt;
  const float l = cells_.get(key);
  if (!is_known(l)) return std::nullopt;
  return l;
}

DenseCells EntropyGrid::dense(const rt::CellBox& keys) const {
  DenseCells d;
  const Eigen::Vector3i lo = keys.lo.cwiseMax(origin_key_), hi = keys.hi.cwiseMin(origin_key_ + spec_.dims);
  d.spec.resolution_m = spec_.resolution_m;
  d.spec.origin_m = spec_.resolution_m * lo.cast<float>();
  d.occupied_threshold_log_odds = config_.sensor.occupied_threshold_log_odds();
  if ((hi.array() <= lo.array()).any()) return d;
  d.spec.dims = hi - lo;
  if (static_cast<double>(d.spec.dims.x()) * d.spec.dims.y() * d.spec.dims.z() > static_cast<double>(std::numeric_limits<std::int32_t>::max())) {
    throw std::invalid_argument("EntropyGrid::dense: more than 2^31 - 1 cells requested");
  }
  d.log_odds.assign(d.spec.cell_count(), 0.0f);
  d.observed.assign(d.spec.cell_count(), 0);
  for (int z = 0; z < d.spec.dims.z(); ++z)
    for (int y = 0; y < d.spec.dims.y(); ++y)
      for (int x = 0; x < d.spec.dims.x(); ++x) {
        const float l = cells_.get(lo + Eigen::Vector3i(x, y, z));
        if (!is_known(l)) continue;
        const std::size_t i = d.spec.linear(x, y, z);
        d.log_odds[i] = l;
        d.observed[i] = 1;
      }
  return d;
}

void EntropyGrid::set_region(std::shared_ptr<const CellSet> region) {
  region_ = std::move(region);
  region_known_ = 0;
  if (!region_) return;
  static_assert(CellSet::kEdgeLog2 == kBlockEdgeLog2, "region and cell blocks share their keys");
  region_->for_each_block([&](const Eigen::Vector3i& bkey, const CellSet::Block& bits) {
    const Cells::Block* blk = cells_.find_block(bkey);
    if (!blk) return;
    for (int i = 0; i < Cells::kBlockCells; ++i) {
      // Cell i = x + 8 (y + 8 z) of the block is bit x + 8 y of word z of the set.
      const bool in = (bits.words[static_cast<std::size_t>(i >> 6)] >> (i & 63)) & 1u;
      if (in && is_known(blk->cells[static_cast<std::size_t>(i)])) ++region_known_;
    }
  });
}

double EntropyGrid::region_known_fraction() const {
  const std::size_t n = region_cells();
  return n == 0 ? 0.0 : static_cast<double>(region_known_) / static_cast<double>(n);
}

void EntropyGrid::insert_scan(rt::Runtime& runtime, const Frame& frame) {
  const ScanRays rays = scan_rays(frame, config_.sensor.r_max());
  insert_rays(runtime, rays.batch());
}

void EntropyGrid::insert_rays(rt::Runtime& runtime, const rt::RayBatch& rays) {
  rt::validate_raytrace(rays, rt::GridSpec{Eigen::Vector3f::Zero(), Eigen::Vector3i::Ones(), spec_.resolution_m}, {});
  const std::size_t n = rays.ray_count(), groups = rays.origin_count();
  if (n == 0) return;
  group_begin_.assign(rays.group_begin.begin(), rays.group_begin.end());
  if (group_begin_.empty()) {
    group_begin_.resize(groups + 1);
    for (std::size_t g = 0; g <= groups; ++g) group_begin_[g] = static_cast<std::uint32_t>(groups == 1 ? (g ? n : 0) : g);
  }
  // Each ray as the kernel would prepare it for one dense grid over the bounds (gmmx_rt_prepare):
  // cut at r_max (then a free sample), in cell units of the bounds' frame.
  const float gx = spec_.origin_m.x(), gy = spec_.origin_m.y(), gz = spec_.origin_m.z();
  const float inv = 1.0f / spec_.resolution_m;
  const float max_range = config_.sensor.r_max();
  origins_c_.resize(3 * groups);
  endpoints_c_.resize(3 * n);
  occupied_.resize(n);
  for (std::size_t g = 0; g < groups; ++g) {
    const float ox = rays.origins_m[3 * g], oy = rays.origins_m[3 * g + 1], oz = rays.origins_m[3 * g + 2];
    origins_c_[3 * g] = (ox - gx) * inv;
    origins_c_[3 * g + 1] = (oy - gy) * inv;
    origins_c_[3 * g + 2] = (oz - gz) * inv;
    for (std::size_t j = group_begin_[g]; j < group_begin_[g + 1]; ++j) {
      float dx = rays.endpoints_m[3 * j] - ox, dy = rays.endpoints_m[3 * j + 1] - oy, dz = rays.endpoints_m[3 * j + 2] - oz;
      std::uint8_t occ = rays.occupied[j] ? 1 : 0;
      const float len2 = dx * dx + dy * dy + dz * dz;
      if (len2 > max_range * max_range) {
        const float scale = max_range / std::sqrt(len2);
        dx *= scale;
        dy *= scale;
        dz *= scale;
        occ = 0;
      }
      endpoints_c_[3 * j] = (ox + dx - gx) * inv;
      endpoints_c_[3 * j + 1] = (oy + dy - gy) * inv;
      endpoints_c_[3 * j + 2] = (oz + dz - gz) * inv;
      occupied_[j] = occ;
    }
  }
  if (insert_window(runtime, 0, groups)) return;
  // Too spread out for one window: one origin group at a time (each bounded by r_max).
  for (std::size_t g = 0; g < groups; ++g) {
    if (!insert_window(runtime, g, g + 1)) {
      throw std::invalid_argument("EntropyGrid: one origin's rays span more than 2^26 cells; lower r_max_m");
    }
  }
}

bool EntropyGrid::insert_window(rt::Runtime& runtime, std::size_t group_begin, std::size_t group_end) {
  const std::size_t r0 = group_begin_[group_begin], r1 = group_begin_[group_end];
  if (r0 == r1) return true;
  // The window: every origin and (cut) end point of these groups with one cell of margin, clipped to
  // the bounds. Where it is not the bounds' face, no ray reaches its face, so the kernel's clip to it
  // is the clip to the bounds.
  double mn[3], mx[3];
  for (int a = 0; a < 3; ++a) {
    mn[a] = std::numeric_limits<double>::infinity();
    mx[a] = -mn[a];
  }
  auto grow = [&](const float* p) {
    for (int a = 0; a < 3; ++a) {
      mn[a] = std::min(mn[a], static_cast<double>(p[a]));
      mx[a] = std::max(mx[a], static_cast<double>(p[a]));
    }
  };
  for (std::size_t g = group_begin; g < group_end; ++g) grow(&origins_c_[3 * g]);
  for (std::size_t j = r0; j < r1; ++j) grow(&endpoints_c_[3 * j]);
  Eigen::Vector3i K, dims;
  double cells = 1.0;
  for (int a = 0; a < 3; ++a) {
    const double lo = std::max(0.0, std::floor(mn[a]) - 1.0);
    const double hi = std::min(static_cast<double>(spec_.dims[a]), std::floor(mx[a]) + 2.0);
    if (!(hi > lo)) return true;  // the rays miss the bounds
    K[a] = static_cast<int>(lo);
    dims[a] = static_cast<int>(hi - lo);
    cells *= hi - lo;
  }
  if (cells > static_cast<double>(kMaxWindowCells)) return false;

  // Shift by whole cells into the window: exact in float (every coordinate is >= K there, or K = 0),
  // so the kernel's clip and DDA see the same numbers as over the whole bounds, up to the rounding
  // of its own o + (p - o), and of the entry/exit points of rays crossing the bounds' faces.
  const std::size_t groups = group_end - group_begin;
  win_origins_.resize(3 * groups);
  win_endpoints_.resize(3 * (r1 - r0));
  const float kf[3] = {static_cast<float>(K.x()), static_cast<float>(K.y()), static_cast<float>(K.z())};
  for (std::size_t g = 0; g < groups; ++g)
    for (int a = 0; a < 3; ++a) win_origins_[3 * g + a] = origins_c_[3 * (group_begin + g) + a] - kf[a];
  for (std::size_t j = 0; j < r1 - r0; ++j)
    for (int a = 0; a < 3; ++a) win_endpoints_[3 * j + a] = endpoints_c_[3 * (r0 + j) + a] - kf[a];
  std::vector<std::uint32_t> offsets(groups + 1);
  for (std::size_t g = 0; g <= groups; ++g) offsets[g] = group_begin_[group_begin + g] - static_cast<std::uint32_t>(r0);
  rt::RayBatch batch;
  batch.origins_m = win_origins_;
  batch.endpoints_m = win_endpoints_;
  batch.occupied = std::span<const std::uint8_t>(occupied_).subspan(r0, r1 - r0);
  batch.group_begin = offsets;
  const rt::GridSpec window{Eigen::Vector3f::Zero(), dims, 1.0f};
  rt::raytrace_mark(runtime, batch, window, rt::RaytraceOptions{}, marks_);

  apply_marks(origin_key_ + K, dims, marks_.data(), marks_.size(), false);
  return true;
}

bool EntropyGrid::apply_traversal(const ScanTraversal& scan) {
  if (scan.resolution_m != spec_.resolution_m || (scan.dims.array() <= 0).any() || !scan.marks) return false;
  const std::size_t cells = static_cast<std::size_t>(scan.dims.x()) * static_cast<std::size_t>(scan.dims.y()) *
                            static_cast<std::size_t>(scan.dims.z());
  if (scan.mark_words != (cells + 15) / 16) return false;
  apply_marks(scan.key0, scan.dims, scan.marks, scan.mark_words, true);
  return true;
}

void EntropyGrid::apply_marks(const Eigen::Vector3i& base, const Eigen::Vector3i& dims, const std::uint32_t* marks,
                              std::size_t words, bool clip) {
  // Pass 2 here rather than in the kernel: each update also swaps the cell's entropy term. With
  // `clip`, marks outside the bounds are dropped (a window of our own never has any).
  const std::size_t nx = static_cast<std::size_t>(dims.x()), ny = static_cast<std::size_t>(dims.y());
  const std::size_t count = nx * ny * static_cast<std::size_t>(dims.z());
  const Eigen::Vector3i key_lo = origin_key_, key_hi = origin_key_ + spec_.dims;
  Eigen::Vector3i last_block(std::numeric_limits<int>::min(), 0, 0);
  Cells::Block* block = nullptr;
  for (std::size_t w = 0; w < words; ++w) {
    const std::uint32_t word = marks[w];
    if (word == 0) continue;
    // Coordinates of the word's first cell, then stepped along x (a word may wrap rows and slices).
    std::size_t lin = 16 * w;
    int cx = static_cast<int>(lin % nx), cy = static_cast<int>((lin / nx) % ny), cz = static_cast<int>(lin / (nx * ny));
    for (std::size_t j = 0; j < 16; ++j, ++lin) {
      if (j > 0 && ++cx == static_cast<int>(nx)) {
        cx = 0;
        if (++cy == static_cast<int>(ny)) {
          cy = 0;
          ++cz;
        }
      }
      const std::uint32_t m = (word >> (2 * j)) & 3u;
      if (m == 0 || lin >= count) continue;
      const Eigen::Vector3i key = base + Eigen::Vector3i(cx, cy, cz);
      if (clip && ((key.array() < key_lo.array()).any() || (key.array() >= key_hi.array()).any())) continue;
      const Eigen::Vector3i bkey = Cells::block_of(key);
      if (bkey != last_block) {
        block = &cells_.block(bkey);
        last_block = bkey;
      }
      float& cell = block->cells[static_cast<std::size_t>(Cells::index_in_block(key))];
      const bool was_known = is_known(cell);
      const std::int64_t before = was_known ? entropy_units(cell) : kUnknownUnits;
      // The kernel's pass-2 formula (kernels/raytrace.h gmmx_rt_apply_cell).
      float v = (was_known ? cell : 0.0f) + ((m & rt::kMarkOccupied) ? params_.hit : params_.miss);
      v = v < params_.clamp_min ? params_.clamp_min : (v > params_.clamp_max ? params_.clamp_max : v);
      cell = v;
      if (!was_known) {
        ++known_cells_;
        if (region_ && region_->contains(key)) ++region_known_;
      }
      known_units_ += entropy_units(v) - before;
    }
  }
  entropy_nats_ = max_entropy_nats() + static_cast<double>(known_units_) / kUnitsPerNat;
}

}  // namespace gmmx
