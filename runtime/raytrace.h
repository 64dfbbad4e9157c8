#pragma once
// Batched ray tracing into a dense log-odds grid (Section IV-B, Fig. 4c-d): the kernel behind
// LocalGrid reconstruction, the OG baseline and the evaluation grids.
//
// Semantics (OctoMap insertPointCloud's, made deterministic):
// - a ray is the segment from its sensor origin o to its end point p, both world metres;
// - the segment is clipped to each target box (cell-index boxes of the grid; the whole grid when
//   none is given) and the cells it passes through are found by 3D DDA (Amanatides-Woo) on the
//   clipped part, robust for axis-aligned rays, rays through voxel edges/corners, rays that start
//   outside the grid and zero-length rays (see kernels/raytrace.h for the stepping rule);
// - an occupied sample marks every traversed cell free except the cell containing p, which is marked
//   occupied (if it lies in a target box); a free sample marks every traversed cell free, the cell
//   containing p included;
// - with max_range_m > 0, a ray longer than max_range_m is cut at o + max_range_m * (p - o) / |p - o|
//   and becomes a free sample (OctoMap: no hit beyond the maximum range);
// - pass 1 ORs a 2-bit mark (kMarkFree | kMarkOccupied) into a per-cell mask (16 cells per uint32);
//   pass 2 applies one update per marked cell, occupied winning over free: l += hit or l += miss,
//   clamped to [clamp_min, clamp_max]; an unknown cell starts from the prior l = 0 and becomes known.
//   So every cell is updated at most once per batch, and the result does not depend on ray order,
//   thread count or device.
//
// Cell (ix, iy, iz) covers [origin + i * res, origin + (i + 1) * res) per axis and lives at linear
// index ix + nx * (iy + ny * iz) (the layout of pipeline/map/grid_view.h).

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "runtime/gmm_sample.h"

namespace gmmx::rt {

class Runtime;

/// The most target boxes one call accepts (recenter produces at most 3).
inline constexpr std::size_t kMaxRaytraceBoxes = 8;

/// 2-bit per-cell marks of pass 1.
inline constexpr std::uint8_t kMarkFree = 1;
inline constexpr std::uint8_t kMarkOccupied = 2;

/// Half-open box of cell indices [lo, hi) of a dense grid.
struct CellBox {
  Eigen::Vector3i lo = Eigen::Vector3i::Zero();
  Eigen::Vector3i hi = Eigen::Vector3i::Zero();

  bool empty() const { return (hi.array() <= lo.array()).any(); }
  std::size_t count() const {
    if (empty()) return 0;
    const Eigen::Vector3i d = hi - lo;
    return static_cast<std::size_t>(d.x()) * static_cast<std::size_t>(d.y()) * static_cast<std::size_t>(d.z());
  }
  bool contains(const Eigen::Vector3i& c) const {
    return (c.array() >= lo.array()).all() && (c.array() < hi.array()).all();
  }
  bool operator==(const CellBox&) const = default;
};

/// Geometry of the dense grid being traced into.
struct RayGrid {
  Eigen::Vector3f origin_m = Eigen::Vector3f::Zero();  ///< world position of the min corner of cell (0,0,0)
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();      ///< cells per axis, each >= 1
  float resolution_m = 0.2f;                           ///< cell edge, > 0

  std::size_t cell_count() const {
    return static_cast<std::size_t>(dims.x()) * static_cast<std::size_t>(dims.y()) * static_cast<std::size_t>(dims.z());
  }
  CellBox whole() const { return CellBox{Eigen::Vector3i::Zero(), dims}; }
};

/// A batch of rays. Spans must stay valid for the call.
struct RayBatch {
  std::span<const float> origins_m;          ///< 3 * G floats: xyz of each sensor origin, world
  std::span<const float> endpoints_m;        ///< 3 * N floats: xyz of each end point, world
  std::span<const std::uint8_t> occupied;    ///< N flags: nonzero = occupied sample, 0 = free sample
  /// G + 1 ascending offsets, group_begin[0] = 0, group_begin[G] = N: rays [group_begin[g],
  /// group_begin[g + 1]) start at origin g. Empty: G must be 1 (one origin for every ray) or N (one
  /// origin per ray).
  std::span<const std::uint32_t> group_begin;

  std::size_t ray_count() const { return endpoints_m.size() / 3; }
  std::size_t origin_count() const { return origins_m.size() / 3; }
};

struct RaytraceOptions {
  /// Target boxes in cell indices of the grid (clipped to it); empty = the whole grid. At most
  /// kMaxRaytraceBoxes. Overlapping boxes are allowed (marks are idempotent).
  std::span<const CellBox> boxes;
  /// > 0: rays are cut at this length and become free samples (OctoMap's maxrange); <= 0: unlimited.
  float max_range_m = -1.0f;
};

/// Rays made of GMM samples (the reconstruction's, Sec. IV-B): sample j of component m of `samples`
/// (runtime/gmm_sample.h) is the end point of a ray from origin origin_of[m], an occupied sample iff
/// occupied_of[m] != 0. Equivalent to gmm_sample into a buffer and a RayBatch with group_begin =
/// samples.offsets and one origin per component; the CPU draws and traces in one pass, never
/// storing the samples.
struct SampleRays {
  SampleBatch samples;
  std::span<const float> origins_m;           ///< 3 floats per origin, world
  std::span<const std::uint32_t> origin_of;   ///< per component: index into origins_m / 3
  std::span<const std::uint8_t> occupied_of;  ///< per component: nonzero = occupied samples
};

/// Log-odds increments and clamps of the inverse sensor model (all in log-odds units).
struct LogOddsParams {
  float hit = 0.84729785f;        ///< logit(0.7), OctoMap's prob_hit
  float miss = -0.4054651f;       ///< logit(0.4), OctoMap's prob_miss
  float clamp_min = -2.000028f;   ///< logit(0.1192), OctoMap's clamping_thres_min
  float clamp_max = 3.5110307f;   ///< logit(0.971), OctoMap's clamping_thres_max

  /// From probabilities; throws std::invalid_argument unless 0 < clamp_min <= miss < 0.5 < hit <=
  /// clamp_max < 1.
  static LogOddsParams from_probabilities(double p_hit, double p_miss, double p_clamp_min, double p_clamp_max);
};

/// The log-odds arrays updated by raytrace_insert (cell_count() entries each, grid layout).
struct RayGridArrays {
  float* log_odds = nullptr;           ///< meaningful where observed != 0
  std::uint8_t* observed = nullptr;    ///< 0 = unknown; set to 1 by any update
};

struct RaytraceStats {
  std::size_t rays = 0;            ///< rays in the batch
  std::size_t cells_free = 0;      ///< cells updated with a miss
  std::size_t cells_occupied = 0;  ///< cells updated with a hit
};

/// Words of the pass-1 mask for a grid: ceil(cell_count / 16).
inline std::size_t mark_word_count(const RayGrid& grid) { return (grid.cell_count() + 15) / 16; }
/// The 2-bit mark of cell `linear` in a pass-1 mask.
inline std::uint8_t mark_of(std::span<const std::uint32_t> marks, std::size_t linear) {
  return static_cast<std::uint8_t>((marks[linear >> 4] >> (2 * (linear & 15))) & 3u);
}

/// Throws std::invalid_argument on a malformed grid, batch or options (sizes, non-positive or
/// non-finite resolution, group offsets not ascending, NaN/Inf coordinates, too many boxes).
void validate_raytrace(const RayBatch& batch, const RayGrid& grid, const RaytraceOptions& options);

/// Pass 1 only: marks (resized to mark_word_count(grid) and overwritten) receive the OR of the
/// marks of every ray, without touching any log-odds. Used where the updates go to another store
/// (the OG baseline's sparse global map, the entropy grid's incremental sum).
void raytrace_mark(Runtime& runtime, const RayBatch& batch, const RayGrid& grid, const RaytraceOptions& options,
                   std::vector<std::uint32_t>& marks);

/// Pass 1 + pass 2: traces the batch and applies the updates to the arrays.
RaytraceStats raytrace_insert(Runtime& runtime, const RayBatch& batch, const RayGrid& grid, RayGridArrays arrays,
                              const LogOddsParams& params, const RaytraceOptions& options = {});
/// The same, leaving pass 1's mask in `marks` (marks_words(grid) words, as raytrace_mark gives it):
/// for a caller that applies the same scan to a second grid on the same lattice.
RaytraceStats raytrace_insert(Runtime& runtime, const RayBatch& batch, const RayGrid& grid, RayGridArrays arrays,
                              const LogOddsParams& params, const RaytraceOptions& options,
                              std::vector<std::uint32_t>& marks);

/// raytrace_insert for rays made of GMM samples. Throws std::invalid_argument on a malformed sample
/// batch (validate_sample_batch), origin indices out of range or per-component spans of the wrong size.
RaytraceStats raytrace_insert_samples(Runtime& runtime, const SampleRays& rays, const RayGrid& grid, RayGridArrays arrays,
                                      const LogOddsParams& params, const RaytraceOptions& options = {});

}  // namespace gmmx::rt
