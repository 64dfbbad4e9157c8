#pragma once
// The windowed vs windowless study of Section VI (Fig. 6): one scan is fitted with W windows of M
// components (the paper's 10 x 10 per GMM) and windowless with W * M components, the occupancy of
// the region around the sensor is reconstructed from each fit by resampling N_o + N_f points and ray
// tracing them to the sensor origin, and each reconstruction is scored by ROC AUC against the grid
// made by ray tracing the raw scan with the inverse sensor model, at several resolutions.

#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/mapping/mapping_config.h"
#include "pipeline/sensor_model.h"
#include "pipeline/types.h"
#include "runtime/runtime.h"

namespace gmmx::explore {

struct AucStudyConfig {
  SensorModel sensor;                       ///< r_max 5 m and the inverse sensor model (Sec. VI)
  mapping::MappingConfig windowed;          ///< W = 10, M = 10 (the paper's)
  std::vector<float> resolutions_m{0.1f, 0.2f, 0.4f};  ///< Fig. 6
  std::uint64_t seed = 1;                   ///< resampling seed
  /// Half-extent of the evaluated cube around the sensor, m; 0: r_max (everything the scan maps).
  float half_extent_m = 0.0f;
};

struct AucStudyRow {
  float resolution_m = 0.0f;
  double auc_windowed = 0.0;
  double auc_windowless = 0.0;
  std::size_t cells_scored = 0;  ///< known cells of the reference grid
};

struct AucStudyResult {
  std::vector<AucStudyRow> rows;
  double fit_windowed_s = 0.0;    ///< wall time of fit_scan, windowed
  double fit_windowless_s = 0.0;  ///< wall time of fit_scan, one window of W * M components
  int windows = 0;
  int components_per_window = 0;
  std::size_t points = 0;
};

/// Runs the study on one frame. Throws std::invalid_argument on an empty frame or a bad config.
AucStudyResult auc_study(rt::Runtime& runtime, const Frame& frame, const AucStudyConfig& config = {});

nlohmann::json to_json(const AucStudyResult& r);

}  // namespace gmmx::explore
