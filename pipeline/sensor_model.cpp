#include "pipeline/sensor_model.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace gmmx {

void SensorModel::validate() const {
  if (!(std::isfinite(r_max_m) && r_max_m > 0.0))
    throw std::invalid_argument("SensorModel.r_max_m must be finite and > 0, got " + std::to_string(r_max_m));
  if (!(p_occupied > 0.0 && p_occupied < 1.0))
    throw std::invalid_argument("SensorModel.p_occupied must be in (0, 1), got " + std::to_string(p_occupied));
  (void)log_odds_params();
}

rt::LogOddsParams SensorModel::log_odds_params() const {
  return rt::LogOddsParams::from_probabilities(p_hit, p_miss, p_clamp_min, p_clamp_max);
}

float SensorModel::occupied_threshold_log_odds() const {
  return static_cast<float>(std::log(p_occupied / (1.0 - p_occupied)));
}

}  // namespace gmmx
