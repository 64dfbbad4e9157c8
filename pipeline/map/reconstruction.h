#pragma once
// Reconstruction of occupancy from the GMM map (Section IV-B, Fig. 4c-d): samples of each keyframe's
// occupied GMM G are ray traced as hits and samples of its free GMM F as free-space rays, each to that
// keyframe's own sensor origin, with the batched ray-tracing kernel (runtime/raytrace.h) into the
// LocalGrid (pipeline/map/local_grid.h).
//
// How many samples: a mixture fitted on N points is resampled with sample_ratio * N points (the
// paper resamples as many points as were fitted), so a component m of a keyframe gets about
// sample_ratio * pi_m * N samples (largest-remainder apportionment over the selected components,
// pipeline/map/gmm_sampling.h), all thinned by one factor when their sum exceeds max_samples. The samples of a component are a pure function of (seed, keyframe
// id, G or F, component index): reconstructing the same region twice gives the same grid, on every
// backend.

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

#include "pipeline/keyframe.h"
#include "pipeline/map/gmm_map.h"
#include "pipeline/map/local_grid.h"

namespace gmmx {

namespace rt {
class Runtime;
}

/// What a reconstructed cell's log-odds say. One call traces every sample at once, so each cell gets
/// one update, hit or miss, however many scans the map's keyframes summarise there.
enum class ReconstructionCertainty {
  /// The sensor model's increment: every reconstructed cell reads as observed once (p = 0.4 free,
  /// 0.7 occupied), the literal form of Sec. IV-B; for evaluating the map's occupancy.
  Observation,
  /// The sensor model's clamps: the map's classification at full certainty (p = 0.1192 free,
  /// 0.971 occupied), as the cells the vehicle mapped read in an occupancy grid that saw them
  /// scan after scan. The onboard local grid's choice: with one-observation cells, the CSQMI of
  /// space the vehicle mapped and left stays near that of unknown space, and the planner is drawn
  /// back into it whenever it re-enters the local grid (docs/map.md).
  Clamped,
};
ReconstructionCertainty parse_reconstruction_certainty(const std::string& text);  ///< observation|clamped

struct ReconstructionOptions {
  std::uint64_t seed = 0;     ///< Philox seed of the resampling
  double sample_ratio = 1.0;  ///< samples per fitted point (paper: 1, as many as the scan had)
  /// Rays longer than this are cut there and become free rays (OctoMap's maxrange); <= 0: no cut.
  /// Off by default: samples of G lie within about r_max of their origin by construction.
  float max_range_m = -1.0f;
  /// Most samples one call draws, over all its mixtures (2^26, about 2300 VLP-16 scans' worth, a few
  /// seconds of ray tracing). A larger request is thinned uniformly: every mixture's
  /// sample_ratio * N is scaled by max_samples / requested, so a map that claims more points than
  /// are plausible (supports are only capped per mixture, by the input policy) answers in bounded time.
  std::size_t max_samples = std::size_t{1} << 26;
  ReconstructionCertainty certainty = ReconstructionCertainty::Observation;
  /// Rays mark cells free only up to the first cell on their way from the keyframe origin that is
  /// occupied in the grid or that an occupied sample of the same call ends in (rt::RaytraceOptions::
  /// free_stops_at_occupied; occupied samples still mark their end cells). Off: the literal
  /// Sec. IV-B, where a sample drawn from a component's tail beyond a wall (an occupied one a few
  /// centimetres deep, a free one metres away) clears the wall's cells and the rock behind them.
  bool free_rays_stop = false;

  /// Throws std::invalid_argument on a negative or non-finite ratio or max_samples = 0.
  void validate(const std::string& path = "ReconstructionOptions") const;
};

struct ReconstructionStats {
  std::size_t keyframes = 0;       ///< keyframes that contributed
  std::size_t components = 0;      ///< components sampled
  std::size_t samples_occupied = 0;
  std::size_t samples_free = 0;
  std::size_t cells_free = 0;      ///< cell updates of the ray tracing (runtime/raytrace.h)
  std::size_t cells_occupied = 0;
  double thinning = 1.0;           ///< factor max_samples applied to the requested samples (1: none)
};

/// Fills the novel boxes of a recenter (LocalGrid::recenter's result) from GmmMap::submap of their
/// world boxes: samples each selected keyframe's components and ray traces them to its sensor origin,
/// clipped to the novel boxes. Nothing happens for an empty list or map.
ReconstructionStats reconstruct_novel_boxes(rt::Runtime& runtime, const GmmMap& map, LocalGrid& grid,
                                            std::span<const NovelBox> novel, const ReconstructionOptions& options = {});

/// Reconstructs a whole grid (e.g. LocalGrid::covering(box)) from the map: every keyframe component
/// whose origin -> mean segment meets the grid's box is sampled and ray traced, clipped to the grid.
ReconstructionStats reconstruct_region(rt::Runtime& runtime, const GmmMap& map, LocalGrid& grid,
                                       const ReconstructionOptions& options = {});

/// Traces the given submap (GmmMap::submap's result) into the grid, clipped to the local cell boxes
/// (empty: the whole grid). The building block of the two above.
ReconstructionStats reconstruct_submap(rt::Runtime& runtime, const Submap& submap, LocalGrid& grid,
                                       std::span<const CellBox> boxes, const ReconstructionOptions& options = {});

/// MCG-mode insertion of the current frame through its fresh GMMs: samples the keyframe's G (hits)
/// and F (free rays) and ray traces them from its sensor origin into the whole grid.
ReconstructionStats insert_keyframe(rt::Runtime& runtime, const Keyframe& keyframe, LocalGrid& grid,
                                    const ReconstructionOptions& options = {});

}  // namespace gmmx
