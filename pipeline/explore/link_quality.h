#pragma once
// Base-station map quality (harness side, issue #13): how well a map rebuilt from what the link
// delivered reproduces the world, beside the map the robot holds. Each map is reconstructed over the
// exploration bounds (pipeline/map/reconstruction.h, Observation certainty, a fixed seed) at the
// evaluation's 0.2 m and scored against the world mesh's occupancy on the same lattice:
//   - occupied: cells a triangle overlaps (sim::blocked_cells), free: the free space reachable from
//     the start (sim::reachable_cached, the coverage ground truth);
//   - the observed region: cells the reference map's reconstruction knows (the onboard map's, which
//     link format v1 delivers unchanged), so every map is scored on the same cells and a cell a
//     lossy map loses scores 0.5;
//   - AUC: ROC AUC of each reconstruction's occupancy probability on the observed cells the ground
//     truth labels (pipeline/map/roc.h);
//   - entropy reduction: N ln 2 - sum of the binary entropies of the reconstruction's N cells
//     (unknown cells count ln 2), the information the map holds about the bounds.
// The rate-distortion sweep codes a map's keyframes with each of a list of v2 quantisations and
// scores the decoded map the same way.

#include <cstddef>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/map/block_grid.h"
#include "pipeline/map/gmm_map.h"
#include "pipeline/map/link.h"
#include "pipeline/sim/mesh.h"
#include "pipeline/types.h"

namespace gmmx::rt {
class Runtime;
}

namespace gmmx::explore {

/// The world's occupancy on the evaluation lattice inside the bounds.
struct OccupancyTruth {
  Box bounds;
  float resolution_m = 0.2f;
  CellSet occupied;
  std::shared_ptr<const CellSet> free;
};

/// Voxelises the mesh inside the bounds; `free` is the reachable free space from the start (pass the
/// explorer's, or nullptr to compute it through sim::reachable_cached).
OccupancyTruth occupancy_truth(rt::Runtime& runtime, const sim::TriangleMesh& mesh, const Box& bounds, const Eigen::Vector3f& start_m,
                               float resolution_m, std::shared_ptr<const CellSet> free = nullptr);

struct MapQuality {
  double auc = 0.0;                     ///< against the ground truth, on the observed region
  std::size_t occupied_cells = 0;       ///< observed cells the truth labels occupied
  std::size_t free_cells = 0;           ///< observed cells the truth labels free
  std::size_t known_cells = 0;          ///< cells the reconstruction knows (whole bounds)
  double entropy_reduction_nats = 0.0;  ///< N ln 2 - H over the bounds
  std::size_t components = 0;
};
nlohmann::json to_json(const MapQuality& q);

/// Scores maps[i] for every i; maps[0] is the reference whose known cells are the observed region.
/// Throws std::invalid_argument for an empty list or a reference whose reconstruction observes no
/// labelled cell of both classes.
std::vector<MapQuality> map_quality(rt::Runtime& runtime, const OccupancyTruth& truth, std::span<const GmmMap* const> maps,
                                    std::uint64_t seed = 0);

struct RateDistortionRow {
  link::KeyframeCoding coding;
  std::size_t bytes = 0;  ///< all v2 keyframe messages
  std::size_t components = 0;
  double bits_per_component = 0.0;
  MapQuality quality;
};

/// Row 0 is the map as given (v1: 40 bytes a component, its reconstruction the reference), then one
/// row per coding: every keyframe encoded in v2 with it, decoded, scored.
std::vector<RateDistortionRow> rate_distortion(rt::Runtime& runtime, const OccupancyTruth& truth, std::span<const Keyframe> keyframes,
                                               std::span<const link::KeyframeCoding> codings, std::uint64_t seed = 0);
nlohmann::json to_json(std::span<const RateDistortionRow> rows);

/// "mean,log_sd,ratio,weight_bits[,floor]" for both mixtures, or "OCC/FREE" with one such list each
/// (std::invalid_argument naming the text otherwise).
link::KeyframeCoding parse_coding(const std::string& text);
std::string to_string(const link::KeyframeCoding& coding);

}  // namespace gmmx::explore
