#pragma once
// One scan to the occupied and free GMMs of a keyframe (Section IV-A, Fig. 3): split, azimuth
// windows, windowed EM of all 2 W windows in one kernel launch per iteration, merge (Eqs. (5)-(6)),
// transform to the world frame with T_W_S.

#include <cstddef>
#include <vector>

#include "pipeline/keyframe.h"
#include "pipeline/mapping/em_fit.h"
#include "pipeline/mapping/mapping_config.h"
#include "pipeline/mapping/scan_split.h"
#include "pipeline/types.h"
#include "runtime/runtime.h"

namespace gmmx::mapping {

struct WindowSummary {
  std::size_t points = 0;
  int components = 0;
  int iterations = 0;
  bool converged = false;
  double mean_log_likelihood = 0.0;  ///< nats per point, of the last E-step
};

struct StageTimes {
  double split_s = 0.0;    ///< occupied/free split
  double windows_s = 0.0;  ///< azimuth ordering and windowing
  double em_s = 0.0;       ///< initialisation + EM of all windows
  double merge_s = 0.0;    ///< Eqs. (5)-(6) and the transform to the world frame
  double total_s = 0.0;
};

struct FitResult {
  Gmm occupied;  ///< G, world frame, support = occupied points
  Gmm free;      ///< F, world frame, support = free points
  std::vector<WindowSummary> occupied_windows;
  std::vector<WindowSummary> free_windows;
  std::size_t dropped_non_finite = 0;
  std::size_t dropped_zero_range = 0;
  StageTimes times;

  /// Support-weighted mean log-likelihood per point of the occupied (free) windows.
  double occupied_mean_log_likelihood() const;
  double free_mean_log_likelihood() const;
  int max_iterations() const;
  /// The keyframe this fit makes (pose and time of the frame).
  Keyframe keyframe(const Frame& frame, std::uint64_t id) const;
};

/// Throws std::invalid_argument on an invalid config. An empty scan (or one with no valid point)
/// gives empty mixtures with support 0. Every covariance of the result is SPD.
FitResult fit_scan(rt::Runtime& runtime, const Frame& frame, const SensorModel& sensor, const MappingConfig& config);

/// The same from a scan already split (split_scan with the same config): windows, EM, merge and the
/// transform by T_W_S. times.split_s is 0.
FitResult fit_split(rt::Runtime& runtime, const SplitScan& split, const Pose& T_W_S, const MappingConfig& config);

}  // namespace gmmx::mapping
