#include "pipeline/explore/auc_study.h"

#include <chrono>
#include <stdexcept>

#include "pipeline/map/gmm_map.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/map/roc.h"
#include "pipeline/mapping/fit_scan.h"

namespace gmmx::explore {

namespace {

struct TimedFit {
  Keyframe keyframe;
  double seconds = 0.0;
};

TimedFit timed_fit(rt::Runtime& runtime, const Frame& frame, const SensorModel& sensor,
                   const mapping::MappingConfig& config) {
  const auto t0 = std::chrono::steady_clock::now();
  const mapping::FitResult fit = mapping::fit_scan(runtime, frame, sensor, config);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return {fit.keyframe(frame, 0), s};
}

}  // namespace

AucStudyResult auc_study(rt::Runtime& runtime, const Frame& frame, const AucStudyConfig& config) {
  if (frame.points.cols() == 0 && frame.no_return_dirs.cols() == 0)
    throw std::invalid_argument("auc_study: the frame has no points");
  if (config.resolutions_m.empty()) throw std::invalid_argument("auc_study: no resolution given");
  mapping::MappingConfig windowless = config.windowed;
  windowless.windows = 1;
  windowless.components = config.windowed.windows * config.windowed.components;

  AucStudyResult result;
  result.windows = config.windowed.windows;
  result.components_per_window = config.windowed.components;
  result.points = static_cast<std::size_t>(frame.points.cols() + frame.no_return_dirs.cols());
  TimedFit windowed = timed_fit(runtime, frame, config.sensor, config.windowed);
  TimedFit whole = timed_fit(runtime, frame, config.sensor, windowless);
  result.fit_windowed_s = windowed.seconds;
  result.fit_windowless_s = whole.seconds;

  const GmmMapConfig map_config;
  GmmMap windowed_map(map_config, config.sensor), whole_map(map_config, config.sensor);
  windowed_map.add(std::move(windowed.keyframe));
  whole_map.add(std::move(whole.keyframe));

  const float half = config.half_extent_m > 0.0f ? config.half_extent_m : config.sensor.r_max();
  const Eigen::Vector3f o = frame.T_W_S.translation().cast<float>();
  Box box{o - Eigen::Vector3f::Constant(half), o + Eigen::Vector3f::Constant(half)};
  ReconstructionOptions options;
  options.seed = config.seed;
  for (const float res : config.resolutions_m) {
    ReferenceGridConfig ref_config;
    ref_config.box = box;
    ref_config.resolution_m = res;
    ref_config.sensor = config.sensor;
    const LocalGrid reference = reference_grid(runtime, std::span<const Frame>(&frame, 1), ref_config);
    LocalGridConfig grid_config;
    grid_config.resolution_m = res;
    LocalGrid a = LocalGrid::covering(box, grid_config, config.sensor);
    LocalGrid b = LocalGrid::covering(box, grid_config, config.sensor);
    reconstruct_region(runtime, windowed_map, a, options);
    reconstruct_region(runtime, whole_map, b, options);
    const OccupancyAuc auc_a = occupancy_auc(reference.view(), a.view());
    const OccupancyAuc auc_b = occupancy_auc(reference.view(), b.view());
    result.rows.push_back({res, auc_a.auc, auc_b.auc, auc_a.positives + auc_a.negatives});
  }
  return result;
}

nlohmann::json to_json(const AucStudyResult& r) {
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& row : r.rows)
    rows.push_back({{"resolution_m", row.resolution_m},
                    {"auc_windowed", row.auc_windowed},
                    {"auc_windowless", row.auc_windowless},
                    {"cells_scored", row.cells_scored}});
  return {{"rows", rows},
          {"fit_windowed_s", r.fit_windowed_s},
          {"fit_windowless_s", r.fit_windowless_s},
          {"windows", r.windows},
          {"components_per_window", r.components_per_window},
          {"points", r.points}};
}

}  // namespace gmmx::explore
