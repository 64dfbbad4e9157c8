#include "pipeline/sensor_model.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "pipeline/field_check.h"

namespace gmmx {

void SensorModel::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.positive("r_max_m", r_max_m);
  // rt::LogOddsParams::from_probabilities: 0 < p_clamp_min <= p_miss < 0.5 < p_hit <= p_clamp_max < 1.
  f.in("p_hit", p_hit, 0.5, 1.0, "()");
  f.in("p_miss", p_miss, 0.0, 0.5, "()");
  f.in("p_clamp_min", p_clamp_min, 0.0, {"p_miss", p_miss}, "(]");
  f.in("p_clamp_max", p_clamp_max, {"p_hit", p_hit}, 1.0, "[)");
  f.probability("p_occupied", p_occupied);
}

rt::LogOddsParams SensorModel::log_odds_params() const {
  return rt::LogOddsParams::from_probabilities(p_hit, p_miss, p_clamp_min, p_clamp_max);
}

float SensorModel::occupied_threshold_log_odds() const {
  return static_cast<float>(std::log(p_occupied / (1.0 - p_occupied)));
}

}  // namespace gmmx
