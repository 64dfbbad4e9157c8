#pragma once
// The base station's products from a KeyframeStore (docs/team.md, "Base station"): the merged GMM
// map, its occupancy reconstruction over a box, a digest of that grid (two stations holding the same
// keyframes reconstruct the same grid, whatever order the keyframes arrived in), and the team's
// coverage of a region over time.

#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/map/block_grid.h"
#include "pipeline/map/gmm_map.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/sensor_model.h"
#include "pipeline/team/keyframe_store.h"
#include "pipeline/types.h"
#include "runtime/runtime.h"

namespace gmmx::team {

/// The store's keyframes (team ids) in a GMM map, in the store's (robot, id) order.
GmmMap team_map(const KeyframeStore& store, const SensorModel& sensor = {});

/// The map reconstructed over box at resolution_m (reconstruct_region, resampling seed `seed`).
LocalGrid reconstruct_team_map(rt::Runtime& runtime, const GmmMap& map, const Box& box, float resolution_m,
                               std::uint64_t seed, const SensorModel& sensor = {});

/// FNV-1a (64 bit) over the grid's dims, origin, resolution, log-odds and observed flags.
std::uint64_t grid_digest(const LocalGrid& grid);

struct CoverageSample {
  double t_s = 0.0;            ///< keyframe stamps up to this time are in
  std::size_t keyframes = 0;
  double coverage = 0.0;       ///< known share of the region's cells
};

/// The team's coverage of `region` (lattice keys at resolution_m, e.g. the reachable free space)
/// over time: keyframes inserted in stamp order (ties by robot and id) into a grid covering box, the
/// known share of the region sampled every period_s of stamp time and after the last keyframe.
std::vector<CoverageSample> coverage_over_time(rt::Runtime& runtime, const KeyframeStore& store, const CellSet& region,
                                               const Box& box, float resolution_m, double period_s, std::uint64_t seed,
                                               const SensorModel& sensor = {});

}  // namespace gmmx::team
