#include "pipeline/map/og_map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "runtime/runtime.h"

namespace gmmx {

namespace {
// Largest dense window one batch is traced through (cells): 2 bits each, 16 MiB of marks. A batch
// whose window is larger (scans far apart in one batch) is traced one origin group at a time.
constexpr std::size_t kMaxWindowCells = std::size_t{1} << 26;

int floor_div(double v, double res) {
  const double k = std::floor(v / res);
  if (!(std::abs(k) < 1.0e9)) throw std::invalid_argument("OG map: coordinate too far from the origin for the lattice");
  return static_cast<int>(k);
}
}  // namespace

SparseLogOddsGrid::SparseLogOddsGrid(float resolution_m, rt::LogOddsParams params, std::size_t memory_limit_bytes)
    : resolution_m_(resolution_m), params_(params), grid_(std::numeric_limits<float>::quiet_NaN(), memory_limit_bytes) {
  if (!(resolution_m > 0.0f) || !std::isfinite(resolution_m)) {
    throw std::invalid_argument("SparseLogOddsGrid: resolution_m must be finite and > 0");
  }
}

Eigen::Vector3i SparseLogOddsGrid::key_of(const Eigen::Vector3f& p_W) const {
  return Eigen::Vector3i(floor_div(static_cast<double>(p_W.x()), static_cast<double>(resolution_m_)),
                         floor_div(static_cast<double>(p_W.y()), static_cast<double>(resolution_m_)),
                         floor_div(static_cast<double>(p_W.z()), static_cast<double>(resolution_m_)));
}

Eigen::Vector3f SparseLogOddsGrid::center_of(const Eigen::Vector3i& key) const {
  return (key.cast<double>().array() + 0.5).matrix().cast<float>() * resolution_m_;
}

std::optional<float> SparseLogOddsGrid::log_odds(const Eigen::Vector3i& key) const {
  const float l = grid_.get(key);
  if (l != l) return std::nullopt;  // NaN: unknown
  return l;
}

bool SparseLogOddsGrid::update(const Eigen::Vector3i& key, bool occupied, float* new_log_odds) {
  float& cell = grid_.at(key);
  const bool was_known = cell == cell;
  const float old = was_known ? cell : 0.0f;
  // The same formula as the dense grids (kernels/raytrace.h gmmx_rt_apply_cell).
  float v = old + (occupied ? params_.hit : params_.miss);
  v = std::clamp(v, params_.clamp_min, params_.clamp_max);
  cell = v;
  if (!was_known) ++known_;
  if (new_log_odds) *new_log_odds = v;
  return !was_known || v != old;
}

void SparseLogOddsGrid::clear() {
  grid_.clear();
  known_ = 0;
}

rt::GridSpec ray_window(const rt::RayBatch& batch, float resolution_m, float max_range_m) {
  if (!(resolution_m > 0.0f) || !std::isfinite(resolution_m)) throw std::invalid_argument("ray_window: bad resolution");
  Box b = ray_bounds(batch);
  rt::GridSpec g;
  g.resolution_m = resolution_m;
  if (batch.ray_count() == 0) {
    g.dims = Eigen::Vector3i::Ones();
    return g;
  }
  if (max_range_m > 0.0f) {
    // Rays are cut at max_range_m from their origin, so nothing is traced beyond the origins' box
    // grown by it.
    Eigen::Vector3f olo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity()), ohi = -olo;
    for (std::size_t i = 0; i + 2 < batch.origins_m.size(); i += 3) {
      const Eigen::Vector3f o(batch.origins_m[i], batch.origins_m[i + 1], batch.origins_m[i + 2]);
      olo = olo.cwiseMin(o);
      ohi = ohi.cwiseMax(o);
    }
    b.min = b.min.cwiseMax(olo - Eigen::Vector3f::Constant(max_range_m));
    b.max = b.max.cwiseMin(ohi + Eigen::Vector3f::Constant(max_range_m));
  }
  const double res = static_cast<double>(resolution_m);
  Eigen::Vector3i lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = floor_div(static_cast<double>(b.min[a]), res) - 1;  // one cell of margin each side
    hi[a] = floor_div(static_cast<double>(b.max[a]), res) + 2;
  }
  g.origin_m = (lo.cast<double>() * res).cast<float>();
  g.dims = hi - lo;
  return g;
}

OgMap::OgMap(const OgMapConfig& config, const SensorModel& sensor)
    : config_(config), sensor_(sensor), global_(config.resolution_m, (sensor.validate(), sensor.log_odds_params())) {}

Changeset OgMap::insert_scan(rt::Runtime& runtime, const Frame& frame, LocalGrid* local) {
  const ScanRays rays = scan_rays(frame, sensor_.r_max());
  return insert_rays(runtime, rays.batch(), local);
}

Changeset OgMap::insert_rays(rt::Runtime& runtime, const rt::RayBatch& rays, LocalGrid* local) {
  Changeset changes;
  if (local) {
    if (std::abs(local->spec().resolution_m - config_.resolution_m) > 1e-6f * config_.resolution_m ||
        (local->config().lattice_anchor_m.array() != 0.0f).any()) {
      throw std::invalid_argument("OgMap: the local grid must share the global lattice (same resolution, anchor 0)");
    }
  }
  const float res = config_.resolution_m;
  auto process = [&](const rt::RayBatch& batch) {
    const rt::GridSpec window = ray_window(batch, res, sensor_.r_max());
    if (window.cell_count() > kMaxWindowCells) return false;
    rt::RaytraceOptions opt;
    opt.max_range_m = sensor_.r_max();
    rt::raytrace_mark(runtime, batch, window, opt, marks_);
    const Eigen::Vector3i key0(
        static_cast<int>(std::lround(static_cast<double>(window.origin_m.x()) / static_cast<double>(res))),
        static_cast<int>(std::lround(static_cast<double>(window.origin_m.y()) / static_cast<double>(res))),
        static_cast<int>(std::lround(static_cast<double>(window.origin_m.z()) / static_cast<double>(res))));
    const std::size_t nx = static_cast<std::size_t>(window.dims.x()), ny = static_cast<std::size_t>(window.dims.y());
    const std::size_t cells = window.cell_count();
    for (std::size_t w = 0; w < marks_.size(); ++w) {
      const std::uint32_t word = marks_[w];
      if (word == 0) continue;
      for (std::size_t j = 0; j < 16; ++j) {
        const std::uint32_t m = (word >> (2 * j)) & 3u;
        const std::size_t lin = 16 * w + j;
        if (m == 0 || lin >= cells) continue;
        const Eigen::Vector3i c(static_cast<int>(lin % nx), static_cast<int>((lin / nx) % ny), static_cast<int>(lin / (nx * ny)));
        const Eigen::Vector3i key = key0 + c;
        float v = 0.0f;
        if (global_.update(key, (m & rt::kMarkOccupied) != 0, &v)) changes.push_back({global_.center_of(key), v});
      }
    }
    return true;
  };
  if (!process(rays)) {
    // Too spread out for one window: one batch per origin group (each bounded by r_max).
    const std::size_t groups = rays.origin_count();
    std::vector<std::uint32_t> per_ray;
    std::span<const std::uint32_t> gb = rays.group_begin;
    if (gb.empty()) {
      per_ray.resize(groups + 1);
      for (std::size_t g = 0; g <= groups; ++g) per_ray[g] = static_cast<std::uint32_t>(groups == 1 ? (g ? rays.ray_count() : 0) : g);
      gb = per_ray;
    }
    for (std::size_t g = 0; g < groups; ++g) {
      rt::RayBatch sub;
      sub.origins_m = rays.origins_m.subspan(3 * g, 3);
      sub.endpoints_m = rays.endpoints_m.subspan(3 * gb[g], 3 * (gb[g + 1] - gb[g]));
      sub.occupied = rays.occupied.subspan(gb[g], gb[g + 1] - gb[g]);
      if (!process(sub)) throw std::invalid_argument("OgMap: one origin's rays span more than 2^26 cells; lower r_max_m");
    }
    // Changes of a voxel touched by several groups: keep its last value, once, in key order below.
  }
  // Ascending key order (z, y, x), one entry per voxel with its final value.
  auto key_less = [&](const ChangedVoxel& a, const ChangedVoxel& b) {
    const Eigen::Vector3i ka = global_.key_of(a.center), kb = global_.key_of(b.center);
    if (ka.z() != kb.z()) return ka.z() < kb.z();
    if (ka.y() != kb.y()) return ka.y() < kb.y();
    return ka.x() < kb.x();
  };
  std::stable_sort(changes.begin(), changes.end(), key_less);
  Changeset unique;
  unique.reserve(changes.size());
  for (std::size_t i = 0; i < changes.size(); ++i) {
    if (i + 1 < changes.size() && !key_less(changes[i], changes[i + 1])) continue;  // a later entry of the same key
    unique.push_back(changes[i]);
  }
  if (local) local->insert(runtime, rays, {}, sensor_.r_max());
  return unique;
}

}  // namespace gmmx
