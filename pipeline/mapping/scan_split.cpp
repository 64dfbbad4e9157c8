#include "pipeline/mapping/scan_split.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <tbb/parallel_for.h>

namespace gmmx::mapping {
namespace {

void validate(const MappingConfig& c) {
  if (!(c.r_max_m > 0.0) || !std::isfinite(c.r_max_m)) throw std::invalid_argument("r_max_m must be finite and > 0");
  if (!(c.min_range_m >= 0.0) || !(c.min_range_m < c.r_max_m))
    throw std::invalid_argument("min_range_m must be >= 0 and < r_max_m");
  if (c.windows < 1) throw std::invalid_argument("windows must be >= 1");
  if (c.components < 1) throw std::invalid_argument("components must be >= 1");
}

/// Returns per block of the split (fixed: the output does not depend on the thread count).
constexpr Eigen::Index kSplitBlock = 4096;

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
  // First pass: the class of every return and no-return direction; second pass: the copies, into
  // matrices of the exact size (no index lists, no intermediate free-point buffer). The returns go
  // in fixed blocks, in parallel in the caller's TBB arena; each block's counts give the offsets of
  // its copies, so the output is in scan order whatever ran which block.
  enum : std::uint8_t { kDrop, kOccupied, kFree };
  std::vector<std::uint8_t> cls(static_cast<std::size_t>(n + nd), kDrop);
  struct Counts {
    Eigen::Index occupied = 0, free = 0;
    std::size_t non_finite = 0, zero_range = 0;
  };
  const std::size_t blocks = static_cast<std::size_t>((n + kSplitBlock - 1) / kSplitBlock);
  std::vector<Counts> counts(blocks + 1);  // + 1: the no-return directions
  auto block_range = [&](std::size_t b) {
    const auto begin = static_cast<Eigen::Index>(b) * kSplitBlock;
    return std::pair{begin, std::min(n, begin + kSplitBlock)};
  };
  auto classify = [&](std::size_t b) {
    Counts& c = counts[b];
    const auto [begin, end] = block_range(b);
    for (Eigen::Index i = begin; i < end; ++i) {
      const Eigen::Vector3f p = frame.points.col(i);
      if (!p.allFinite()) {
        ++c.non_finite;
        continue;
      }
      const float r = p.norm();
      if (!(r >= r_min) || r == 0.0f) {
        ++c.zero_range;
        continue;
      }
      const bool occupied = r < r_max;
      cls[static_cast<std::size_t>(i)] = occupied ? kOccupied : kFree;
      (occupied ? c.occupied : c.free) += 1;
    }
  };
  tbb::parallel_for(std::size_t{0}, blocks, classify);
  for (Eigen::Index i = 0; i < nd; ++i) {
    Counts& c = counts[blocks];
    const Eigen::Vector3f d = frame.no_return_dirs.col(i);
    if (!d.allFinite()) {
      ++c.non_finite;
      continue;
    }
    if (!(d.cast<double>().norm() > 1e-12)) {
      ++c.zero_range;
      continue;
    }
    cls[static_cast<std::size_t>(n + i)] = kFree;
    ++c.free;
  }
  // Exclusive offsets of each block's copies.
  std::vector<std::pair<Eigen::Index, Eigen::Index>> start(blocks + 1);
  Eigen::Index n_occ = 0, n_free = 0;
  for (std::size_t b = 0; b <= blocks; ++b) {
    start[b] = {n_occ, n_free};
    n_occ += counts[b].occupied;
    n_free += counts[b].free;
    out.dropped_non_finite += counts[b].non_finite;
    out.dropped_zero_range += counts[b].zero_range;
  }
  out.occupied.resize(3, n_occ);
  out.free.resize(3, n_free);
  // Far returns and no-return beams, in that order: r_max * unit direction (Fig. 3).
  auto copy = [&](std::size_t b) {
    auto [o, f] = start[b];
    const auto [begin, end] = block_range(b);
    for (Eigen::Index i = begin; i < end; ++i) {
      const std::uint8_t c = cls[static_cast<std::size_t>(i)];
      if (c == kOccupied) {
        out.occupied.col(o++) = frame.points.col(i);
      } else if (c == kFree) {
        const Eigen::Vector3d p = frame.points.col(i).cast<double>();
        out.free.col(f++) = (p * (config.r_max_m / p.norm())).cast<float>();
      }
    }
  };
  tbb::parallel_for(std::size_t{0}, blocks, copy);
  Eigen::Index f = start[blocks].second;
  for (Eigen::Index i = 0; i < nd; ++i) {
    if (cls[static_cast<std::size_t>(n + i)] != kFree) continue;
    const Eigen::Vector3d d = frame.no_return_dirs.col(i).cast<double>();
    out.free.col(f++) = (d * (config.r_max_m / d.norm())).cast<float>();
  }
  return out;
}

WindowedPoints azimuth_windows(const Points& points, int windows) {
  const Points* parts[] = {&points};
  return azimuth_windows(parts, windows);
}

WindowedPoints azimuth_windows(std::span<const Points* const> parts, int windows) {
  if (windows < 1) throw std::invalid_argument("azimuth_windows: windows must be >= 1");
  constexpr std::size_t kSectors = 4096;
  const std::size_t W = static_cast<std::size_t>(windows);
  Eigen::Index total = 0;
  for (const Points* p : parts) total += p->cols();
  WindowedPoints out;
  out.points.resize(3, total);
  out.offsets.reserve(parts.size() * W + 1);
  out.offsets.push_back(0);
  std::vector<std::uint16_t> sector;
  std::vector<std::size_t> count(kSectors + 1);
  std::size_t base = 0;
  for (const Points* part : parts) {
    const Points& points = *part;
    const std::size_t n = static_cast<std::size_t>(points.cols());
    sector.resize(n);
    std::fill(count.begin(), count.end(), base);
    for (std::size_t i = 0; i < n; ++i) {
      const float a = pseudo_azimuth(points(0, static_cast<Eigen::Index>(i)), points(1, static_cast<Eigen::Index>(i)));
      auto s = static_cast<std::size_t>(a * (static_cast<float>(kSectors) / 4.0f));
      s = std::min(s, kSectors - 1);
      sector[i] = static_cast<std::uint16_t>(s);
      ++count[s + 1];
    }
    for (std::size_t s = 0; s < kSectors; ++s) count[s + 1] += count[s] - base;
    for (std::size_t i = 0; i < n; ++i)
      out.points.col(static_cast<Eigen::Index>(count[sector[i]]++)) = points.col(static_cast<Eigen::Index>(i));
    for (std::size_t w = 1; w <= W; ++w) out.offsets.push_back(base + w * n / W);
    base += n;
  }
  return out;
}

}  // namespace gmmx::mapping
