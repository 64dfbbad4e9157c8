#include "pipeline/mapping/scan_split.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <tbb/parallel_for.h>

namespace gmmx::mapping {
namespace {

void validate(const SensorModel& sensor, const MappingConfig& c) {
  sensor.validate();
  validate_with_r_max(c, sensor.r_max_m, "MappingConfig");
}

/// Points per block of the split and of the azimuth sort (fixed: the output does not depend on the
/// thread count).
constexpr Eigen::Index kSplitBlock = 4096;

/// The sector of (x, y) among `sectors` equal sectors of a pseudo-angle in [0, 4) that is monotone
/// in the azimuth atan2(y, x) mapped to [0, 2 pi): the "diamond angle" (0 for x = y = 0 or NaN).
/// Written with selects, not branches, so that the compiler vectorises the loop over points.
std::uint16_t sector_of(float x, float y, std::size_t sectors) {
  const float s = std::abs(x) + std::abs(y);
  const float xs = x / s, ys = y / s;
  const float upper = x >= 0.0f ? ys : 1.0f - xs;
  const float lower = x < 0.0f ? 2.0f - ys : 3.0f + xs;
  float a = y >= 0.0f ? upper : lower;
  a = s > 0.0f ? a : 0.0f;
  auto k = static_cast<std::size_t>(a * (static_cast<float>(sectors) / 4.0f));
  return static_cast<std::uint16_t>(std::min(k, sectors - 1));
}

}  // namespace

SplitScan split_scan(const Frame& frame, const SensorModel& sensor, const MappingConfig& config) {
  validate(sensor, config);
  SplitScan out;
  const double r_max_m = sensor.r_max_m;
  const auto r_max = static_cast<float>(r_max_m);
  const auto r_min = static_cast<float>(config.min_range_m);
  const Eigen::Index n = frame.points.cols(), nd = frame.no_return_dirs.cols();
  // First pass: the class of every return and no-return direction; second pass: the copies, into
  // matrices of the exact size (no index lists, no intermediate free-point buffer). The returns go
  // in fixed blocks, in parallel in the caller's TBB arena; each block's counts give the offsets of
  // its copies, so the output is in scan order whatever ran which block.
  constexpr std::uint8_t kDrop = SplitScan::kDropped, kOccupied = SplitScan::kOccupied, kFree = SplitScan::kFree;
  std::vector<std::uint8_t>& cls = out.classes;
  cls.assign(static_cast<std::size_t>(n + nd), kDrop);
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
        out.free.col(f++) = (p * (r_max_m / p.norm())).cast<float>();
      }
    }
  };
  tbb::parallel_for(std::size_t{0}, blocks, copy);
  Eigen::Index f = start[blocks].second;
  for (Eigen::Index i = 0; i < nd; ++i) {
    if (cls[static_cast<std::size_t>(n + i)] != kFree) continue;
    const Eigen::Vector3d d = frame.no_return_dirs.col(i).cast<double>();
    out.free.col(f++) = (d * (r_max_m / d.norm())).cast<float>();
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
  // A stable counting sort on the sectors, in fixed blocks of kSplitBlock points of each part that
  // run in parallel in the caller's TBB arena: each block counts its sectors, the offsets of sector
  // s in block b are the counts of s in the blocks before b (after all points of the sectors before
  // s), and each block scatters its points in scan order. The result is the serial sort's, bit for
  // bit, whatever ran which block.
  struct Block {
    std::size_t part;
    Eigen::Index begin, end;
  };
  std::vector<Block> blocks;
  std::vector<std::size_t> part_base(parts.size() + 1, 0);
  for (std::size_t q = 0; q < parts.size(); ++q) {
    const Eigen::Index n = parts[q]->cols();
    for (Eigen::Index b = 0; b < n; b += kSplitBlock) blocks.push_back({q, b, std::min(n, b + kSplitBlock)});
    part_base[q + 1] = part_base[q] + static_cast<std::size_t>(n);
  }
  if (part_base.back() > std::numeric_limits<std::uint32_t>::max())
    throw std::invalid_argument("azimuth_windows: more than 2^32 - 1 points");
  WindowedPoints out;
  out.points.resize(3, static_cast<Eigen::Index>(part_base.back()));
  std::vector<std::uint16_t> sector(part_base.back());
  // Per block: its sector counts, then the output column of its next point of each sector.
  std::vector<std::uint32_t> slot(blocks.size() * kSectors, 0);
  tbb::parallel_for(std::size_t{0}, blocks.size(), [&](std::size_t b) {
    const Block& blk = blocks[b];
    const float* p = parts[blk.part]->data();
    std::uint16_t* sec = sector.data() + part_base[blk.part];
    for (Eigen::Index i = blk.begin; i < blk.end; ++i) sec[i] = sector_of(p[3 * i], p[3 * i + 1], kSectors);
    std::uint32_t* count = slot.data() + b * kSectors;
    for (Eigen::Index i = blk.begin; i < blk.end; ++i) ++count[sec[i]];
  });
  for (std::size_t q = 0, b0 = 0; q < parts.size(); ++q) {
    std::size_t b1 = b0;
    while (b1 < blocks.size() && blocks[b1].part == q) ++b1;
    auto next = static_cast<std::uint32_t>(part_base[q]);
    for (std::size_t s = 0; s < kSectors; ++s)
      for (std::size_t b = b0; b < b1; ++b) {
        std::uint32_t& v = slot[b * kSectors + s];
        const std::uint32_t c = v;
        v = next;
        next += c;
      }
    b0 = b1;
  }
  tbb::parallel_for(std::size_t{0}, blocks.size(), [&](std::size_t b) {
    const Block& blk = blocks[b];
    const Points& points = *parts[blk.part];
    const std::uint16_t* sec = sector.data() + part_base[blk.part];
    std::uint32_t* next = slot.data() + b * kSectors;
    for (Eigen::Index i = blk.begin; i < blk.end; ++i) out.points.col(next[sec[i]]++) = points.col(i);
  });
  out.offsets.reserve(parts.size() * W + 1);
  out.offsets.push_back(0);
  for (std::size_t q = 0; q < parts.size(); ++q) {
    const std::size_t n = part_base[q + 1] - part_base[q];
    for (std::size_t w = 1; w <= W; ++w) out.offsets.push_back(part_base[q] + w * n / W);
  }
  return out;
}

}  // namespace gmmx::mapping
