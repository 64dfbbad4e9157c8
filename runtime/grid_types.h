#pragma once
// The geometry of a dense voxel lattice, one type for the pipeline's grids (local grid, OG map,
// entropy grid, frontier memory), the ray-tracing kernel and the CSQMI kernel.
//
// Cell (ix, iy, iz) covers [origin_m + i * resolution_m, origin_m + (i + 1) * resolution_m) per
// axis and is stored at linear index ix + nx * (iy + ny * iz).
#include <cstddef>

#include <Eigen/Core>

namespace gmmx::rt {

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

/// Origin, cells per axis and cell edge of a dense grid.
struct GridSpec {
  Eigen::Vector3f origin_m = Eigen::Vector3f::Zero();  ///< world position of the min corner of cell (0,0,0)
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();      ///< cells per axis (the kernels require each >= 1)
  float resolution_m = 0.2f;                           ///< cell edge, > 0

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
    return ((p - origin_m) / resolution_m).array().floor().cast<int>();
  }
  Eigen::Vector3f center_of(int ix, int iy, int iz) const {
    return origin_m + resolution_m * (Eigen::Vector3f(float(ix), float(iy), float(iz)) + Eigen::Vector3f::Constant(0.5f));
  }
  Eigen::Vector3f max_corner() const { return origin_m + resolution_m * dims.cast<float>(); }
  /// Every cell of the grid as a box.
  CellBox whole() const { return CellBox{Eigen::Vector3i::Zero(), dims}; }
};

}  // namespace gmmx::rt
