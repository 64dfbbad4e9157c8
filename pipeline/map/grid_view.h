#pragma once
// A read-only view of a dense voxel grid (the local occupancy grid), the contract between the
// mapping side (pipeline/map/local_grid.h) and its consumers (planner, metrics, kernels).
//
// The lattice is rt::GridSpec (runtime/grid_types.h: cell (ix, iy, iz) at linear index
// ix + nx * (iy + ny * iz)). A cell is unknown until it is first observed; a known
// cell's occupancy is its log-odds l, p = 1 / (1 + exp(-l)).

#include <cmath>
#include <cstddef>
#include <cstdint>

#include <Eigen/Core>

#include "runtime/grid_types.h"

namespace gmmx {

/// The lattice geometry, shared with the ray-tracing and CSQMI kernels.
using rt::GridSpec;

/// Occupancy classes with OctoMap's convention: occupied iff known and p > occupied_threshold.
enum class CellClass : std::uint8_t { Unknown = 0, Free = 1, Occupied = 2 };

struct GridView {
  GridSpec spec;
  const float* log_odds = nullptr;      ///< cell_count() values; meaningful where observed[i] != 0
  const std::uint8_t* observed = nullptr;  ///< cell_count() flags, 0 = unknown
  float occupied_threshold_log_odds = 0.0f;  ///< p = 0.5, as OctoMap

  bool known(std::size_t i) const { return observed[i] != 0; }
  /// Probability of occupancy; 0.5 for unknown cells (the prior).
  float probability(std::size_t i) const {
    return known(i) ? 1.0f / (1.0f + std::exp(-log_odds[i])) : 0.5f;
  }
  CellClass classify(std::size_t i) const {
    if (!known(i)) return CellClass::Unknown;
    return log_odds[i] > occupied_threshold_log_odds ? CellClass::Occupied : CellClass::Free;
  }
};

/// The cells one ray-traced scan touched: the ray tracer's pass-1 mask (runtime/raytrace.h: 2 bits
/// per cell, kMarkFree | kMarkOccupied, 16 cells per word) over a box of lattice keys, so that a
/// second grid on the same lattice can apply the scan without tracing it again.
struct ScanTraversal {
  Eigen::Vector3i key0 = Eigen::Vector3i::Zero();  ///< lattice key of the box's cell (0, 0, 0)
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();  ///< cells per axis (linear order as GridSpec)
  float resolution_m = 0.0f;
  const std::uint32_t* marks = nullptr;            ///< ceil(cells / 16) words
  std::size_t mark_words = 0;
};

}  // namespace gmmx
