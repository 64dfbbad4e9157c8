#pragma once
// The simulated spinning LiDAR (Section VI-A: the paper simulates a 3D LiDAR in its cave). Beams are
// evenly spaced in elevation over the vertical field of view; each of `azimuth_samples` columns
// fires all beams at once. A scan is instantaneous at the frame time (no motion distortion, as the
// vehicle's pose is ground truth). Sensor frame: x forward, y left, z up; azimuth is measured
// counter-clockwise from +x, elevation up from the xy plane.
//
// Scan order: for each azimuth column (0, 1, ..., azimuth_samples - 1), each beam (lowest first):
// ray index = column * beams + beam. Frame::points keeps that order (returns only), so consecutive
// points are azimuth slices; Frame::no_return_dirs holds the beams with no return, same order.
//
// Range model: a beam returns if the mesh is hit at true range r in [min_range_m, max_range_m];
// its measured range is r + N(0, range_noise_std_m^2), the noise drawn from Random123 Philox keyed
// by (seed, frame sequence) with the ray pair index as counter (Box-Muller: rays 2j and 2j + 1 take
// the two outputs of one draw), so a scan does not depend on the thread count or packet size. Hits closer than min_range_m (the blind zone) are discarded, neither point
// nor no-return; beams with nothing within max_range_m are no-returns.

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/sim/ray_caster.h"
#include "pipeline/types.h"
#include "runtime/thread_budget.h"

namespace gmmx::sim {

struct LidarConfig {
  int beams = 16;                        ///< VLP-16-like default
  double elevation_min_deg = -15.0;      ///< VLP-16: +-15 deg vertical field of view, 2 deg apart
  double elevation_max_deg = 15.0;
  int azimuth_samples = 1800;            ///< VLP-16 at 10 Hz: 0.2 deg azimuth resolution
  double rate_hz = 10.0;                 ///< scans per second
  float max_range_m = 100.0f;            ///< physical maximum range (VLP-16: 100 m)
  float min_range_m = 0.5f;              ///< blind zone: closer hits are discarded
  float range_noise_std_m = 0.03f;       ///< VLP-16 datasheet: +-3 cm typical accuracy
  std::uint64_t seed = 1;                ///< noise seed
  TraceMode trace_mode = TraceMode::Packet16;

  /// Throws std::invalid_argument naming the bad field.
  void validate(const std::string& path = "LidarConfig") const;
  int rays() const { return beams * azimuth_samples; }
};

class Lidar {
 public:
  explicit Lidar(const LidarConfig& config = {});

  const LidarConfig& config() const { return config_; }
  /// Unit ray directions in the sensor frame, 3 x rays(), in scan order.
  const Eigen::Matrix3Xf& directions() const { return dirs_S_; }
  /// The order rays are traced in: tiles of 16 neighbouring azimuths of one beam, so each
  /// rtcIntersect16 packet spans 16 x 0.2 deg of one ring (coherent) rather than 30 deg of a column.
  const std::vector<std::uint32_t>& trace_order() const { return trace_order_; }

  /// One scan from pose T_W_S at time t_s. `sequence` keys the noise (use the frame counter).
  /// The rays are traced over `budget` (nullptr: the calling thread).
  Frame scan(const RayCaster& caster, const Pose& T_W_S, double t_s, std::uint64_t sequence,
             const rt::ThreadBudget* budget = nullptr) const;

  /// The noiseless hit distance of every ray (RayCaster::kNoHit beyond max_range_m), scan order.
  void true_ranges(const RayCaster& caster, const Pose& T_W_S, float* out, const rt::ThreadBudget* budget) const;

  /// The range noise of ray `ray` in frame `sequence`, metres (N(0, range_noise_std_m^2)).
  float noise(std::uint64_t sequence, std::uint32_t ray) const;

 private:
  LidarConfig config_;
  Eigen::Matrix3Xf dirs_S_;
  std::vector<std::uint32_t> trace_order_;
};

}  // namespace gmmx::sim
