#pragma once
// A built-in synthetic LiDAR scan: an analytic VLP-16-like sensor (16 beams over +-15 deg, 1800
// azimuth samples = 28,800 beams) inside a simple room (an axis-aligned box with a vertical
// cylindrical pillar and a box-shaped crate), ray-cast in closed form. No files needed: it is the
// input of `gmmx fit --synthetic`, the tests and the benchmarks.

#include <cstdint>

#include "pipeline/types.h"

namespace gmmx::mapping {

struct SyntheticScanConfig {
  int beams = 16;                      ///< VLP-16: 16 lasers
  double min_elevation_deg = -15.0;    ///< VLP-16 vertical field of view
  double max_elevation_deg = 15.0;
  int azimuth_samples = 1800;          ///< VLP-16 at 10 Hz: 0.2 deg resolution
  double max_range_m = 100.0;          ///< VLP-16 nominal range; beams that hit nothing are no-returns
  double range_noise_m = 0.01;         ///< 1-sigma Gaussian range noise (VLP-16 spec: +-3 cm)
  std::uint64_t seed = 1;              ///< Philox seed of the noise
  // Room: sensor at the origin, floor 1.2 m below it; walls at x = -4.5, 7, y = -3.5, 4.
  Eigen::Vector3d room_min{-4.5, -3.5, -1.2};
  Eigen::Vector3d room_max{7.0, 4.0, 1.8};
  Eigen::Vector2d pillar_xy{2.0, 1.0};  ///< vertical cylinder axis (floor to ceiling)
  double pillar_radius_m = 0.35;
  Eigen::Vector3d crate_min{-2.5, -2.0, -1.2};
  Eigen::Vector3d crate_max{-1.5, -1.0, -0.4};
  /// If true, the ceiling is open (rays that leave the room upward get no return), so the scan
  /// also exercises no-return free points.
  bool open_ceiling = true;
};

/// The frame: T_W_S identity, returns in firing order (azimuth-major, beams bottom to top), and
/// the unit directions of beams with no return.
Frame synthetic_scan(const SyntheticScanConfig& config = {});

}  // namespace gmmx::mapping
