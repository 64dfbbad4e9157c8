#include "pipeline/mapping/scan_split.h"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace gmmx::mapping {
namespace {

void validate(const MappingConfig& c) {
  if (!(c.r_max_m > 0.0) || !std::isfinite(c.r_max_m)) throw std::invalid_argument("r_max_m must be finite and > 0");
  if (!(c.min_range_m >= 0.0) || !(c.min_range_m < c.r_max_m))
    throw std::invalid_argument("min_range_m must be >= 0 and < r_max_m");
  if (c.windows < 1) throw std::invalid_argument("windows must be >= 1");
  if (c.components < 1) throw std::invalid_argument("components must be >= 1");
}

/// Monotone in the azimuth atan2(y, x) mapped to [0, 2 pi): the "diamond angle" in [0, 4).
float pseudo_azimuth(float x, float y) {
  const float s = std::abs(x) + std::abs(y);
  if (!(s > 0.0f)) return 0.0f;
  if (y >= 0.0f) return x >= 0.0f ? y / s : 1.0f - x / s;
  return x < 0.0f ? 2.0f - y / s : 3.0f + x / s;
}

}  // namespace

SplitScan split_scan(const Frame& frame, const MappingConfig& config) {
  validate(config);
  SplitScan out;
  const auto r_max = static_cast<float>(config.r_max_m);
  const auto r_min = static_cast<float>(config.min_range_m);
  const Eigen::Index n = frame.points.cols(), nd = frame.no_return_dirs.cols();
  std::vector<Eigen::Index> occ, far;
  occ.reserve(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3f p = frame.points.col(i);
    if (!p.allFinite()) {
      ++out.dropped_non_finite;
      continue;
    }
    const float r = p.norm();
    if (!(r >= r_min) || r == 0.0f) {
      ++out.dropped_zero_range;
      continue;
    }
    (r < r_max ? occ : far).push_back(i);
  }
  out.occupied.resize(3, static_cast<Eigen::Index>(occ.size()));
  for (std::size_t k = 0; k < occ.size(); ++k) out.occupied.col(static_cast<Eigen::Index>(k)) = frame.points.col(occ[k]);
  std::vector<Eigen::Vector3f> free;
  free.reserve(far.size() + static_cast<std::size_t>(nd));
  // Far returns and no-return beams, in that order: r_max * unit direction (Fig. 3).
  for (const Eigen::Index i : far) {
    const Eigen::Vector3d p = frame.points.col(i).cast<double>();
    free.push_back((p * (config.r_max_m / p.norm())).cast<float>());
  }
  for (Eigen::Index i = 0; i < nd; ++i) {
    const Eigen::Vector3f d = frame.no_return_dirs.col(i);
    if (!d.allFinite()) {
      ++out.dropped_non_finite;
      continue;
    }
    const double len = d.cast<double>().norm();
    if (!(len > 1e-12)) {
      ++out.dropped_zero_range;
      continue;
    }
    free.push_back((d.cast<double>() * (config.r_max_m / len)).cast<float>());
  }
  out.free.resize(3, static_cast<Eigen::Index>(free.size()));
  for (std::size_t k = 0; k < free.size(); ++k) out.free.col(static_cast<Eigen::Index>(k)) = free[k];
  return out;
}

WindowedPoints azimuth_windows(const Points& points, int windows) {
  if (windows < 1) throw std::invalid_argument("azimuth_windows: windows must be >= 1");
  constexpr std::size_t kSectors = 4096;
  const std::size_t n = static_cast<std::size_t>(points.cols());
  std::vector<std::uint16_t> sector(n);
  std::vector<std::size_t> count(kSectors + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const float a = pseudo_azimuth(points(0, static_cast<Eigen::Index>(i)), points(1, static_cast<Eigen::Index>(i)));
    auto s = static_cast<std::size_t>(a * (static_cast<float>(kSectors) / 4.0f));
    s = std::min(s, kSectors - 1);
    sector[i] = static_cast<std::uint16_t>(s);
    ++count[s + 1];
  }
  for (std::size_t s = 0; s < kSectors; ++s) count[s + 1] += count[s];
  WindowedPoints out;
  out.points.resize(3, static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i)
    out.points.col(static_cast<Eigen::Index>(count[sector[i]]++)) = points.col(static_cast<Eigen::Index>(i));
  const std::size_t W = static_cast<std::size_t>(windows);
  out.offsets.resize(W + 1);
  for (std::size_t w = 0; w <= W; ++w) out.offsets[w] = w * n / W;
  return out;
}

}  // namespace gmmx::mapping
