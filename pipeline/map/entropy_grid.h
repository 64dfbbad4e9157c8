#pragma once
// The evaluation grid of Section VI: a global occupancy grid over the exploration bounds, updated
// from raw scans only (never from the onboard map), giving the map entropy
//   H = -sum_i [p_i ln p_i + (1 - p_i) ln(1 - p_i)]   (nats; unknown cells have p = 0.5, ln 2 each)
// and the explored volume (known cells x voxel volume).
//
// Sparse: only blocks that a ray reached are stored (a BlockGrid of 8^3-cell blocks, NaN log-odds
// for an unknown cell); unknown space costs no memory and its entropy is counted analytically
// (cells of the bounds x ln 2, a 64-bit cell count). A scan is traced into a dense window covering
// its rays (clipped to the bounds) and applied to the blocks, so the cost of a scan follows the scan,
// never the bounds. The window is traced in the bounds' own cell frame (coordinates relative to the
// bounds' corner, shifted by whole cells), so a cell's updates are those of one dense grid over the
// bounds, whatever the window (entropy_grid.cpp: where float rounding can still differ).
//
// The sum is kept incrementally: each update swaps the cell's old term for its new one, so reading it
// every second costs nothing. Region coverage: given a set of "reachable" cells (the ground truth of
// pipeline/sim/reachable.h), the grid also counts the known cells inside it, incrementally.

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/block_grid.h"
#include "pipeline/map/grid_view.h"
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
  SensorModel sensor;         ///< mapping range that splits raw scans, and the inverse sensor model
  /// Memory cap of the stored blocks; beyond it insert_* throws std::length_error.
  std::size_t memory_limit_bytes = kDefaultMapMemoryLimitBytes;
};

/// A dense copy of a box of cells (for checks, displays and tests).
struct DenseCells {
  GridSpec spec;
  std::vector<float> log_odds;         ///< meaningful where observed != 0
  std::vector<std::uint8_t> observed;  ///< 0 = unknown
  float occupied_threshold_log_odds = 0.0f;
  /// A view of these arrays (valid while *this lives and is not resized).
  GridView view() const;
};

class EntropyGrid {
 public:
  /// Cells per block edge of the store (8: chosen by bench_sparse, docs/grid.md).
  static constexpr int kBlockEdgeLog2 = 3;
  using Cells = BlockGrid<float, kBlockEdgeLog2>;

  /// Throws std::invalid_argument on empty/non-finite bounds, a bad resolution or a bad sensor model.
  explicit EntropyGrid(const EntropyGridConfig& config);

  const EntropyGridConfig& config() const { return config_; }
  /// The bounds' lattice: origin (the bounds' min corner snapped down), cells per axis, resolution.
  const GridSpec& spec() const { return spec_; }
  /// Lattice key of the bounds' cell (0, 0, 0).
  const Eigen::Vector3i& origin_key() const { return origin_key_; }
  /// Cells of the bounds (a 64-bit count).
  std::uint64_t cell_count() const { return cell_count_; }

  /// Raw scan, split at r_max (pipeline/map/scan_rays.h); rays are clipped to the bounds.
  void insert_scan(rt::Runtime& runtime, const Frame& frame);
  void insert_rays(rt::Runtime& runtime, const rt::RayBatch& rays);
  /// Applies a scan another grid on the same lattice has traced (e.g. the onboard local grid's, see
  /// Onboard::last_raw_traversal), as insert_rays would: the same updates wherever the two tracers
  /// agree, which is every cell but those of rays grazing a cell face (float rounding of the two
  /// grids' frames). Marks outside the bounds are dropped. The traversal must hold every ray of the
  /// scan (the caller checks that its box holds the scan's r_max ball). Returns false, changing
  /// nothing, when its resolution differs from this grid's or it is malformed.
  bool apply_traversal(const ScanTraversal& scan);

  /// Incremental H in nats.
  double entropy_nats() const { return entropy_nats_; }
  /// H recomputed from every stored cell (for tests and checks).
  double recompute_entropy_nats() const;
  /// H of the all-unknown grid: cells * ln 2.
  double max_entropy_nats() const;
  std::size_t known_cells() const { return known_cells_; }
  double explored_volume_m3() const;

  /// Log-odds of the cell with lattice key k, nullopt when unknown or outside the bounds.
  std::optional<float> log_odds(const Eigen::Vector3i& key) const;
  /// A dense copy of the cells with lattice keys in `keys` (clipped to the bounds; empty if they do
  /// not meet). Throws std::invalid_argument beyond 2^31 cells.
  DenseCells dense(const rt::CellBox& keys) const;
  /// The stored cells (blocks that a ray reached; NaN = unknown).
  const Cells& cells() const { return cells_; }
  std::size_t memory_bytes() const { return cells_.memory_bytes(); }

  /// Region coverage: `region` (lattice keys at this grid's resolution, e.g. the reachable free
  /// space of pipeline/sim/reachable.h) replaces any earlier region; its known cells are counted now
  /// and then kept up to date by every insert.
  void set_region(std::shared_ptr<const CellSet> region);
  const CellSet* region() const { return region_.get(); }
  /// Cells of the region (0 without a region) and those of them that are known.
  std::size_t region_cells() const { return region_ ? region_->count() : 0; }
  std::size_t region_known_cells() const { return region_known_; }
  /// region_known_cells / region_cells (0 without a region or for an empty one).
  double region_known_fraction() const;

  /// Binary entropy of a cell with log-odds l, nats (used by both sums).
  static double cell_entropy_nats(float log_odds);

 private:
  bool insert_window(rt::Runtime& runtime, std::size_t group_begin, std::size_t group_end);
  /// to_units(cell_entropy_nats(l)) through a small cache (same values).
  std::int64_t entropy_units(float log_odds);
  void apply_marks(const Eigen::Vector3i& base_key, const Eigen::Vector3i& dims, const std::uint32_t* marks,
                   std::size_t words, bool clip);

  EntropyGridConfig config_;
  rt::LogOddsParams params_;
  GridSpec spec_;
  Eigen::Vector3i origin_key_ = Eigen::Vector3i::Zero();
  std::uint64_t cell_count_ = 0;
  Cells cells_;
  /// sum over known cells of (term - ln 2), in 2^-32 nats (entropy_grid.cpp: why fixed point).
  std::int64_t known_units_ = 0;
  double entropy_nats_ = 0.0;
  std::size_t known_cells_ = 0;
  std::shared_ptr<const CellSet> region_;
  std::size_t region_known_ = 0;
  // Per-batch scratch: rays in the bounds' cell frame, per-ray group, the window's marks.
  std::vector<float> origins_c_, endpoints_c_;
  std::vector<std::uint8_t> occupied_;
  std::vector<std::uint32_t> group_begin_;
  std::vector<float> win_origins_, win_endpoints_;
  std::vector<std::uint32_t> marks_;
  static constexpr int kUnitsCacheLog2 = 10;
  struct UnitsCacheEntry {
    std::uint32_t bits = 0;
    bool valid = false;
    std::int64_t units = 0;
  };
  std::array<UnitsCacheEntry, std::size_t{1} << kUnitsCacheLog2> units_cache_{};
};

}  // namespace gmmx
