// Reconstruction of occupancy from GMM samples: see reconstruction.h.
#include "pipeline/map/reconstruction.h"

#include <cmath>
#include <stdexcept>
#include <vector>

#include "pipeline/field_check.h"
#include "pipeline/map/gmm_sampling.h"
#include "runtime/raytrace.h"

namespace gmmx {

ReconstructionCertainty parse_reconstruction_certainty(const std::string& text) {
  if (text == "observation") return ReconstructionCertainty::Observation;
  if (text == "clamped") return ReconstructionCertainty::Clamped;
  throw std::invalid_argument("reconstruction certainty must be observation or clamped, got '" + text + "'");
}

void ReconstructionOptions::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.non_negative("sample_ratio", sample_ratio);
  f.finite("max_range_m", max_range_m);  // <= 0: no cut
  f.integer("max_samples", max_samples, std::size_t{1});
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
  // The requested total first, for the one thinning factor that keeps it within max_samples.
  double requested = 0.0;
  for (const auto& k : keyframes)
    for (const Gmm* g : {k.occupied, k.free})
      for (const auto& c : g->components)
        requested += static_cast<double>(c.weight) * static_cast<double>(g->support) * options.sample_ratio;
  const double max_samples = static_cast<double>(options.max_samples);
  if (requested > max_samples) stats.thinning = max_samples / requested;
  for (const auto& k : keyframes) {
    for (int f = 0; f < 2; ++f) {
      const Gmm& g = f ? *k.free : *k.occupied;
      // Component m of this mixture: sample_ratio * pi_m * N samples, apportioned so the mixture's
      // selected components together get the rounded sum of their shares.
      std::vector<double> masses;
      double total = 0.0;
      masses.reserve(g.size());
      for (const auto& c : g.components) {
        const double m =
            static_cast<double>(c.weight) * static_cast<double>(g.support) * options.sample_ratio * stats.thinning;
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
  // Drawn and traced in one kernel call: the CPU never stores the samples (runtime/raytrace.h).
  const SamplePlan plan = plan_samples(sources, counts);
  if (plan.offsets.back() == 0) return stats;
  std::vector<float> origins;
  origins.reserve(3 * keyframes.size());
  for (const auto& k : keyframes) {
    origins.insert(origins.end(), {static_cast<float>(k.origin_W.x()), static_cast<float>(k.origin_W.y()),
                                   static_cast<float>(k.origin_W.z())});
  }
  // Source 2k is keyframe k's G (occupied samples), 2k + 1 its F (free samples).
  std::vector<std::uint32_t> origin_of(plan.source_of.size());
  std::vector<std::uint8_t> occupied_of(plan.source_of.size());
  for (std::size_t c = 0; c < plan.source_of.size(); ++c) {
    origin_of[c] = plan.source_of[c] / 2;
    occupied_of[c] = plan.source_of[c] % 2 == 0 ? 1 : 0;
  }
  for (std::size_t k = 0; k < keyframes.size(); ++k) {
    stats.samples_occupied += plan.source_offsets[2 * k + 1] - plan.source_offsets[2 * k];
    stats.samples_free += plan.source_offsets[2 * k + 2] - plan.source_offsets[2 * k + 1];
  }
  rt::SampleRays rays;
  rays.samples = plan.batch(options.seed);
  rays.origins_m = origins;
  rays.origin_of = origin_of;
  rays.occupied_of = occupied_of;
  rt::RaytraceOptions ro;
  ro.boxes = boxes;
  ro.max_range_m = options.max_range_m;
  ro.free_stops_at_occupied = options.free_rays_stop;
  rt::LogOddsParams params = grid.log_odds_params();
  if (options.certainty == ReconstructionCertainty::Clamped) {
    params.hit = params.clamp_max;
    params.miss = params.clamp_min;
  }
  const rt::RaytraceStats rs = rt::raytrace_insert_samples(runtime, rays, grid.spec(), grid.arrays(), params, ro);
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
  world.min = grid.spec().origin_m;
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
