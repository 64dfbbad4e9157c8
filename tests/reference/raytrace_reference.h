#pragma once
// Brute-force reference of the batched ray-tracing kernel (runtime/raytrace.h), in double: for every
// voxel of a target box, the exact intersection of the segment with the voxel's box.
//
// A float kernel cannot decide voxels that the segment only grazes (passes within float rounding of
// an edge or corner, or lies in a face plane), so the reference returns two mark sets per cell:
//   lower: marks any correct tracer must set — cells whose open interior the segment crosses over a
//          length > eps_cells, the cell holding the (clipped) start point and the end cell;
//   upper: marks a correct tracer may set — cells whose box grown by eps_cells the segment touches.
// Occupied marks go to the end cell floor(e) of occupied samples when it is in a box; an end point
// within eps_cells of a cell face allows the occupied mark on either side.

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "runtime/raytrace.h"

namespace gmmx::reference {

struct RayMarks {
  std::vector<std::uint8_t> lower;  ///< per cell, 2-bit marks (kMarkFree | kMarkOccupied)
  std::vector<std::uint8_t> upper;
};

/// Marks of a batch (same semantics as rt::raytrace_mark: max range cut, boxes clipped to the grid,
/// empty boxes = whole grid), OR-ed over rays.
RayMarks raytrace_marks(const rt::RayBatch& batch, const rt::GridSpec& grid, std::span<const rt::CellBox> boxes,
                        double max_range_m, double eps_cells);

/// Applies a per-cell mark array with the inverse sensor model (occupied wins, prior 0, clamped), in
/// double, rounding to float at the end, as OctoMap's updateNode.
void apply_marks(std::span<const std::uint8_t> marks, std::span<float> log_odds, std::span<std::uint8_t> observed,
                 const rt::LogOddsParams& params);

}  // namespace gmmx::reference
