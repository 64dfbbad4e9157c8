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

#include "runtime/gmm_sample.h"
#include "runtime/raytrace_types.h"

namespace gmmx::rt {

class Runtime;

struct RaytraceOptions {
  /// Target boxes in cell indices of the grid (clipped to it); empty = the whole grid. At most
  /// kMaxRaytraceBoxes. Overlapping boxes are allowed (marks are idempotent).
  std::span<const CellBox> boxes;
  /// > 0: rays are cut at this length and become free samples (OctoMap's maxrange); <= 0: unlimited.
  float max_range_m = -1.0f;
  /// raytrace_insert_samples only: a ray marks cells free only up to the first cell on its way from
  /// the origin that is occupied in the grid (log-odds > 0) or that an occupied sample of the batch
  /// ends in (an occupied sample still marks its end cell), so a reconstruction never clears space
  /// behind its own surfaces (docs/map.md).
  bool free_stops_at_occupied = false;
};

/// Throws std::invalid_argument on a malformed grid, batch or options (sizes, non-positive or
/// non-finite resolution, group offsets not ascending, NaN/Inf coordinates, too many boxes).
void validate_raytrace(const RayBatch& batch, const GridSpec& grid, const RaytraceOptions& options);

/// Pass 1 only: marks (resized to mark_word_count(grid) and overwritten) receive the OR of the
/// marks of every ray, without touching any log-odds. Used where the updates go to another store
/// (the OG baseline's sparse global map, the entropy grid's incremental sum).
void raytrace_mark(Runtime& runtime, const RayBatch& batch, const GridSpec& grid, const RaytraceOptions& options,
                   std::vector<std::uint32_t>& marks);

/// Pass 1 + pass 2: traces the batch and applies the updates to the arrays.
RaytraceStats raytrace_insert(Runtime& runtime, const RayBatch& batch, const GridSpec& grid, RayGridArrays arrays,
                              const LogOddsParams& params, const RaytraceOptions& options = {});
/// The same, leaving pass 1's mask in `marks` (marks_words(grid) words, as raytrace_mark gives it):
/// for a caller that applies the same scan to a second grid on the same lattice.
RaytraceStats raytrace_insert(Runtime& runtime, const RayBatch& batch, const GridSpec& grid, RayGridArrays arrays,
                              const LogOddsParams& params, const RaytraceOptions& options,
                              std::vector<std::uint32_t>& marks);

/// raytrace_insert for rays made of GMM samples. Throws std::invalid_argument on a malformed sample
/// batch (validate_sample_batch), origin indices out of range or per-component spans of the wrong size.
RaytraceStats raytrace_insert_samples(Runtime& runtime, const SampleRays& rays, const GridSpec& grid, RayGridArrays arrays,
                                      const LogOddsParams& params, const RaytraceOptions& options = {});

}  // namespace gmmx::rt
