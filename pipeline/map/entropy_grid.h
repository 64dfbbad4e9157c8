#pragma once
// The evaluation grid of Section VI: a dense global occupancy grid over the exploration bounds,
// updated from raw scans only (never from the onboard map), giving the map entropy
//   H = -sum_i [p_i ln p_i + (1 - p_i) ln(1 - p_i)]   (nats; unknown cells have p = 0.5, ln 2 each)
// and the explored volume (known cells x voxel volume). The sum is kept incrementally: each update
// subtracts the cell's old term and adds its new one, so reading it every second costs nothing.

#include <cstddef>
#include <cstdint>
#include <vector>

#include "pipeline/map/grid_view.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/sensor_model.h"
#include "pipeline/types.h"
#include "runtime/raytrace.h"

namespace gmmx {

namespace rt {
class Runtime;
}

struct EntropyGridConfig {
  Box bounds;                 ///< exploration bounds, world metres (snapped outwards to the lattice)
  float resolution_m = 0.2f;  ///< as the local grid (Sec. VI)
  SensorModel sensor;         ///< the split of raw scans at r_max (Sec. VI) and the inverse sensor model
};

class EntropyGrid {
 public:
  /// Throws std::invalid_argument on empty/non-finite bounds or a bad model.
  explicit EntropyGrid(const EntropyGridConfig& config);

  const EntropyGridConfig& config() const { return config_; }
  const GridSpec& spec() const { return grid_.spec(); }
  GridView view() const { return grid_.view(); }

  /// Raw scan, split at r_max (pipeline/map/scan_rays.h); rays are clipped to the bounds.
  void insert_scan(rt::Runtime& runtime, const Frame& frame);
  void insert_rays(rt::Runtime& runtime, const rt::RayBatch& rays);

  /// Incremental H in nats.
  double entropy_nats() const { return entropy_nats_; }
  /// H recomputed from every cell (for tests and checks).
  double recompute_entropy_nats() const;
  /// H of the all-unknown grid: cells * ln 2.
  double max_entropy_nats() const;
  std::size_t known_cells() const { return known_cells_; }
  double explored_volume_m3() const;

  /// Binary entropy of a cell with log-odds l, nats (used by both sums).
  static double cell_entropy_nats(float log_odds);

 private:
  EntropyGridConfig config_;
  LocalGrid grid_;
  std::int64_t entropy_units_ = 0;  ///< H in 2^-32 nats (entropy_grid.cpp: why fixed point)
  double entropy_nats_ = 0.0;
  std::size_t known_cells_ = 0;
  std::vector<std::uint32_t> marks_;
};

}  // namespace gmmx
