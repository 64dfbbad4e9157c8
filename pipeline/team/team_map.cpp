#include "pipeline/team/team_map.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <tuple>

#include "pipeline/map/reconstruction.h"

namespace gmmx::team {

GmmMap team_map(const KeyframeStore& store, const SensorModel& sensor) {
  GmmMap map(GmmMapConfig{}, sensor);
  for (const auto& [key, e] : store.entries()) map.add(e.keyframe);
  return map;
}

namespace {

LocalGridConfig grid_config(float resolution_m) {
  if (!(std::isfinite(resolution_m) && resolution_m > 0.0f))
    throw std::invalid_argument("team map: resolution must be positive and finite");
  LocalGridConfig c;
  c.resolution_m = resolution_m;
  return c;
}

ReconstructionOptions options(std::uint64_t seed) {
  ReconstructionOptions o;
  o.seed = seed;
  o.certainty = ReconstructionCertainty::Clamped;
  return o;
}

}  // namespace

LocalGrid reconstruct_team_map(rt::Runtime& runtime, const GmmMap& map, const Box& box, float resolution_m,
                               std::uint64_t seed, const SensorModel& sensor) {
  LocalGrid grid = LocalGrid::covering(box, grid_config(resolution_m), sensor);
  if (!map.empty()) reconstruct_region(runtime, map, grid, options(seed));
  return grid;
}

std::uint64_t grid_digest(const LocalGrid& grid) {
  std::uint64_t h = 14695981039346656037ull;
  auto mix = [&](const void* data, std::size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  };
  const GridSpec& s = grid.spec();
  mix(s.dims.data(), sizeof(int) * 3);
  mix(s.origin_m.data(), sizeof(float) * 3);
  mix(&s.resolution_m, sizeof(float));
  mix(grid.log_odds().data(), grid.log_odds().size_bytes());
  mix(grid.observed().data(), grid.observed().size_bytes());
  return h;
}

std::vector<CoverageSample> coverage_over_time(rt::Runtime& runtime, const KeyframeStore& store, const CellSet& region,
                                               const Box& box, float resolution_m, double period_s, std::uint64_t seed,
                                               const SensorModel& sensor) {
  if (!(std::isfinite(period_s) && period_s > 0.0)) throw std::invalid_argument("coverage_over_time: period must be positive");
  std::vector<const KeyframeStore::Entry*> order;
  for (const auto& [key, e] : store.entries()) order.push_back(&e);
  std::stable_sort(order.begin(), order.end(), [](const auto* a, const auto* b) { return a->keyframe.t < b->keyframe.t; });
  LocalGrid grid = LocalGrid::covering(box, grid_config(resolution_m), sensor);
  const ReconstructionOptions ro = options(seed);
  const std::size_t total = region.count();
  auto known_share = [&] {
    if (total == 0) return 0.0;
    std::size_t known = 0;
    const auto observed = grid.observed();
    region.for_each([&](const Eigen::Vector3i& key) {
      const Eigen::Vector3i c = key - grid.origin_key();
      if (grid.spec().in_bounds(c.x(), c.y(), c.z()) && observed[grid.spec().linear(c.x(), c.y(), c.z())]) ++known;
    });
    return static_cast<double>(known) / static_cast<double>(total);
  };
  std::vector<CoverageSample> out;
  double next_t = 0.0;
  std::size_t inserted = 0;
  for (const auto* e : order) {
    while (e->keyframe.t >= next_t + period_s) {  // the samples before this keyframe's stamp
      next_t += period_s;
      out.push_back({next_t, inserted, known_share()});
    }
    insert_keyframe(runtime, e->keyframe, grid, ro);
    ++inserted;
  }
  out.push_back({order.empty() ? 0.0 : std::max(next_t, order.back()->keyframe.t), inserted, known_share()});
  return out;
}

}  // namespace gmmx::team
