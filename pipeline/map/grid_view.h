#pragma once
// A read-only view of a dense voxel grid (the local occupancy grid), the contract between the
// mapping side (pipeline/map/local_grid.h) and its consumers (planner, metrics, kernels).
//
// Cell (ix, iy, iz) covers [origin + i * res, origin + (i + 1) * res) per axis and is stored at
// linear index ix + nx * (iy + ny * iz). A cell is unknown until it is first observed; a known
// cell's occupancy is its log-odds l, p = 1 / (1 + exp(-l)).

#include <cmath>
#include <cstddef>
#include <cstdint>

#include <Eigen/Core>

namespace gmmx {

struct GridSpec {
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();  ///< world position of the min corner of cell (0,0,0), m
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();    ///< cells per axis
  float resolution_m = 0.2f;

  std::size_t cell_count() const {
    return static_cast<std::size_t>(dims.x()) * static_cast<std::size_t>(dims.y()) * static_cast<std::size_t>(dims.z());
  }
  std::size_t linear(int ix, int iy, int iz) const {
    return static_cast<std::size_t>(ix) +
           static_cast<std::size_t>(dims.x()) * (static_cast<std::size_t>(iy) + static_cast<std::size_t>(dims.y()) * static_cast<std::size_t>(iz));
  }
  /// The inverse of linear(): (ix, iy, iz) of linear index i < cell_count().
  Eigen::Vector3i cell_coords(std::size_t i) const {
    const auto nx = static_cast<std::size_t>(dims.x()), ny = static_cast<std::size_t>(dims.y());
    return {static_cast<int>(i % nx), static_cast<int>((i / nx) % ny), static_cast<int>(i / (nx * ny))};
  }
  bool in_bounds(int ix, int iy, int iz) const {
    return ix >= 0 && iy >= 0 && iz >= 0 && ix < dims.x() && iy < dims.y() && iz < dims.z();
  }
  /// Cell containing world point p (may be out of bounds).
  Eigen::Vector3i cell_of(const Eigen::Vector3f& p) const {
    return ((p - origin) / resolution_m).array().floor().cast<int>();
  }
  Eigen::Vector3f center_of(int ix, int iy, int iz) const {
    return origin + resolution_m * (Eigen::Vector3f(float(ix), float(iy), float(iz)) + Eigen::Vector3f::Constant(0.5f));
  }
  Eigen::Vector3f max_corner() const { return origin + resolution_m * dims.cast<float>(); }
};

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
