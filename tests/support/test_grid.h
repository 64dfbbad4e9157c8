#pragma once
// A dense hand-painted occupancy grid for planner and frontier tests.
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/grid_view.h"
#include "pipeline/types.h"

namespace gmmx {

/// A dense test grid with box painting.
struct TestGrid {
  GridSpec spec;
  std::vector<float> log_odds;
  std::vector<std::uint8_t> observed;
  TestGrid(const Eigen::Vector3i& dims, const Eigen::Vector3f& origin, float res) {
    spec.dims = dims;
    spec.origin_m = origin;
    spec.resolution_m = res;
    log_odds.assign(spec.cell_count(), 0.0f);
    observed.assign(spec.cell_count(), 0);
  }
  void set(std::size_t i, CellClass c) {
    observed[i] = c == CellClass::Unknown ? 0 : 1;
    // OctoMap's clamps, where a well-observed cell ends up: logit(0.971), logit(0.1192)
    log_odds[i] = c == CellClass::Occupied ? 3.511f : c == CellClass::Free ? -2.0f : 0.0f;
  }
  /// Paints every cell whose centre lies in [lo, hi).
  void paint(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, CellClass c) {
    for (int z = 0; z < spec.dims.z(); ++z)
      for (int y = 0; y < spec.dims.y(); ++y)
        for (int x = 0; x < spec.dims.x(); ++x) {
          const Eigen::Vector3f p = spec.center_of(x, y, z);
          if ((p.array() >= lo.array()).all() && (p.array() < hi.array()).all()) set(spec.linear(x, y, z), c);
        }
  }
  void fill(CellClass c) {
    for (std::size_t i = 0; i < spec.cell_count(); ++i) set(i, c);
  }
  GridView view() const { return GridView{.spec = spec, .log_odds = log_odds.data(), .observed = observed.data()}; }
  Box box() const { return {spec.origin_m, spec.max_corner()}; }
};

}  // namespace gmmx
