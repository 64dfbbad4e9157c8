#pragma once
// The one sensor and occupancy model of a gmmx system: the mapping range that splits a scan into
// occupied and free samples (Section IV-A, Fig. 3) and the inverse sensor model (log-odds
// increments and clamps) of every occupancy grid: the local grid, the OG baseline's global grid, the
// evaluation's entropy grid, the reconstruction reference and OctoMap exports. Components take it
// from their owner (the onboard module, a harness or a command) instead of keeping copies.

#include <string>

#include "runtime/raytrace.h"

namespace gmmx {

struct SensorModel {
  /// Mapping range (m): returns at range >= r_max_m, and beams without return, become free-space
  /// samples at r_max_m along their direction (Fig. 3). 5 m: the paper's value (Section VI).
  double r_max_m = 5.0;
  // Inverse sensor model (the paper leaves it open): OctoMap's defaults, so the OctoMap oracle and
  // users' expectations agree.
  double p_hit = 0.7;           ///< occupancy probability of a hit
  double p_miss = 0.4;          ///< occupancy probability of a pass-through
  double p_clamp_min = 0.1192;  ///< lower clamp, keeps free cells able to become occupied again
  double p_clamp_max = 0.971;   ///< upper clamp, keeps occupied cells able to become free again
  double p_occupied = 0.5;      ///< occupied iff known and p > this (OctoMap's occupancy threshold)

  /// Throws std::invalid_argument "path.field: must be RANGE, got VALUE" (pipeline/field_check.h).
  void validate(const std::string& path = "SensorModel") const;
  rt::LogOddsParams log_odds_params() const;
  /// logit(p_occupied).
  float occupied_threshold_log_odds() const;
  float r_max() const { return static_cast<float>(r_max_m); }
};

}  // namespace gmmx
