// Reconstruction of occupancy from GMM samples: see reconstruction.h.
#include "pipeline/map/reconstruction.h"

#include <cmath>
#include <stdexcept>
#include <vector>

#include "pipeline/map/gmm_sampling.h"
#include "runtime/raytrace.h"

namespace gmmx {

void ReconstructionOptions::validate() const {
  if (!std::isfinite(sample_ratio) || sample_ratio < 0.0)
    throw std::invalid_argument("ReconstructionOptions: sample_ratio must be finite and >= 0");
  if (!std::isfinite(max_range_m)) throw std::invalid_argument("ReconstructionOptions: max_range_m must be finite");
}

namespace {

/// One keyframe's contribution: its origin and its (selected) G and F with the keyframe's supports.
struct TraceSource {
  std::uint64_t id = 0;
  Eigen::Vector3d origin_W = Eigen::Vector3d::Zero();
  const Gmm* occupied = nullptr;
  const Gmm* free = nullptr;
};

ReconstructionStats trace_sources(rt::Runtime& runtime, std::span<const TraceSource> keyframes, LocalGrid& grid,
                                  std::span<const CellBox> boxes, const ReconstructionOptions& options) {
  options.validate();
  ReconstructionStats stats;
  std::vector<SampleSource> sources;
  std::vector<std::vector<std::uint32_t>> counts;
  sources.reserve(2 * keyframes.size());
  counts.reserve(2 * keyframes.size());
  for (const auto& k : keyframes) {
    for (int f = 0; f < 2; ++f) {
      const Gmm& g = f ? *k.free : *k.occupied;
      // Component m of this mixture: sample_ratio * pi_m * N samples, apportioned so the mixture's
      // selected components together get the rounded sum of their shares.
      std::vector<double> masses;
      double total = 0.0;
      masses.reserve(g.size());
      for (const auto& c : g.components) {
        const double m = static_cast<double>(c.weight) * static_cast<double>(g.support) * options.sample_ratio;
        masses.push_back(m);
        total += m;
      }
      const auto n = static_cast<std::size_t>(std::llround(total));
      counts.push_back(n > 0 ? apportion(masses, n) : std::vector<std::uint32_t>(g.size(), 0));
      sources.push_back({&g, keyframe_stream(k.id, f == 1)});
      stats.components += g.size();
    }
    if (!k.occupied->empty() || !k.free->empty()) ++stats.keyframes;
  }
  const SampleSet samples = sample_gmms_with_counts(runtime, sources, counts, options.seed);
  const std::size_t n = static_cast<std::size_t>(samples.points.cols());
  if (n == 0) return stats;

  std::vector<float> origins;
  std::vector<std::uint32_t> groups;
  std::vector<std::uint8_t> occupied(n, 0);
  origins.reserve(3 * keyframes.size());
  groups.reserve(keyframes.size() + 1);
  for (std::size_t k = 0; k < keyframes.size(); ++k) {
    const Eigen::Vector3d& o = keyframes[k].origin_W;
    origins.insert(origins.end(), {static_cast<float>(o.x()), static_cast<float>(o.y()), static_cast<float>(o.z())});
    groups.push_back(samples.offsets[2 * k]);
    for (std::uint32_t i = samples.offsets[2 * k]; i < samples.offsets[2 * k + 1]; ++i) occupied[i] = 1;
    stats.samples_occupied += samples.offsets[2 * k + 1] - samples.offsets[2 * k];
    stats.samples_free += samples.offsets[2 * k + 2] - samples.offsets[2 * k + 1];
  }
  groups.push_back(static_cast<std::uint32_t>(n));
  rt::RayBatch batch;
  batch.origins_m = origins;
  batch.endpoints_m = std::span<const float>(samples.points.data(), 3 * n);
  batch.occupied = occupied;
  batch.group_begin = groups;
  const rt::RaytraceStats rs = grid.insert(runtime, batch, boxes, options.max_range_m);
  stats.cells_free = rs.cells_free;
  stats.cells_occupied = rs.cells_occupied;
  return stats;
}

}  // namespace

ReconstructionStats reconstruct_submap(rt::Runtime& runtime, const Submap& submap, LocalGrid& grid,
                                       std::span<const CellBox> boxes, const ReconstructionOptions& options) {
  std::vector<TraceSource> src;
  src.reserve(submap.keyframes.size());
  for (const auto& k : submap.keyframes) src.push_back({k.id, k.origin_W, &k.occupied, &k.free});
  return trace_sources(runtime, src, grid, boxes, options);
}

ReconstructionStats reconstruct_novel_boxes(rt::Runtime& runtime, const GmmMap& map, LocalGrid& grid,
                                            std::span<const NovelBox> novel, const ReconstructionOptions& options) {
  options.validate();
  if (novel.empty() || map.empty()) return {};
  std::vector<Box> world;
  std::vector<CellBox> cells;
  for (const auto& b : novel) {
    if (b.cells.empty()) continue;
    world.push_back(b.world);
    cells.push_back(b.cells);
  }
  if (cells.empty()) return {};
  const Submap sm = map.submap(runtime, world);
  if (sm.keyframes.empty()) return {};
  return reconstruct_submap(runtime, sm, grid, cells, options);
}

ReconstructionStats reconstruct_region(rt::Runtime& runtime, const GmmMap& map, LocalGrid& grid,
                                       const ReconstructionOptions& options) {
  options.validate();
  if (map.empty()) return {};
  Box world;
  world.min = grid.spec().origin;
  world.max = grid.spec().max_corner();
  const Box boxes[] = {world};
  const Submap sm = map.submap(runtime, boxes);
  return reconstruct_submap(runtime, sm, grid, {}, options);
}

ReconstructionStats insert_keyframe(rt::Runtime& runtime, const Keyframe& keyframe, LocalGrid& grid,
                                    const ReconstructionOptions& options) {
  const TraceSource src{keyframe.id, keyframe.T_W_S.translation(), &keyframe.occupied, &keyframe.free};
  return trace_sources(runtime, std::span<const TraceSource>(&src, 1), grid, {}, options);
}

}  // namespace gmmx
