#pragma once
// The occupied/free split of Fig. 3 and the azimuth windows of Section IV-A.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "pipeline/mapping/em_fit.h"
#include "pipeline/mapping/mapping_config.h"
#include "pipeline/sensor_model.h"
#include "pipeline/types.h"

namespace gmmx::mapping {

struct SplitScan {
  Points occupied;  ///< sensor frame, returns with min_range_m <= range < r_max_m, scan order
  Points free;      ///< sensor frame, unit direction * r_max_m of far returns and no-return beams
  std::size_t dropped_non_finite = 0;  ///< points or no-return directions with a NaN/Inf coordinate
  std::size_t dropped_zero_range = 0;  ///< returns (or directions) shorter than min_range_m: no direction
  /// The split's decision per entry of the frame, returns first, then no-return directions (the
  /// ray tracing of the same scan follows it, so grids and GMMs see the same split).
  std::vector<std::uint8_t> classes;
  enum : std::uint8_t { kDropped = 0, kOccupied = 1, kFree = 2 };
};

/// Fig. 3: a return at range >= sensor.r_max_m, and every no-return direction, becomes the free-space
/// point r_max_m * unit direction; a return closer than r_max_m is occupied. Non-finite and
/// zero-length entries are dropped and counted. Throws std::invalid_argument on a bad config.
/// Fixed blocks of returns run in parallel in the caller's TBB arena (fit_scan: the thread
/// budget's); the result does not depend on the thread count.
SplitScan split_scan(const Frame& frame, const SensorModel& sensor, const MappingConfig& config);

/// Orders points by azimuth (counter-clockwise from the sensor's +x axis, a stable bucket sort on
/// 4096 sectors of a monotone pseudo-angle, so points of one sector keep their scan order) and cuts
/// them into `windows` runs of consecutive points of (nearly) equal count: window w holds sorted
/// points [w N / W, (w + 1) N / W). Fewer points than windows leaves some windows empty.
WindowedPoints azimuth_windows(const Points& points, int windows);

/// azimuth_windows of several point sets into one WindowedPoints: the W windows of *parts[0], then
/// the W windows of *parts[1], ... (fit_scan's batch of occupied and free windows, with no copy).
WindowedPoints azimuth_windows(std::span<const Points* const> parts, int windows);

}  // namespace gmmx::mapping
