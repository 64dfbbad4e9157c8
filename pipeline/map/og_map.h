#pragma once
// The occupancy-grid (OG) baseline of Section VI: raw scans ray traced (runtime/raytrace.h) into a
// global sparse log-odds grid, the map the robot would transmit, and into the local grid; each
// scan's changeset (the voxels whose log-odds changed, 4 float32 each: x, y, z, log-odds) is what
// the link carries (serialised by pipeline/map/link.h).

#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/block_grid.h"
#include "pipeline/map/grid_view.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/scan_rays.h"
#include "pipeline/sensor_model.h"
#include "pipeline/types.h"
#include "runtime/raytrace.h"

namespace gmmx {

namespace rt {
class Runtime;
}

/// One changed voxel of a changeset: its centre (world metres) and its new log-odds.
struct ChangedVoxel {
  Eigen::Vector3f center;
  float log_odds = 0.0f;
};
using Changeset = std::vector<ChangedVoxel>;

/// A global sparse log-odds grid on the world lattice (cell boundaries at k * resolution_m, as
/// OctoMap's keys and LocalGrid's default lattice): a BlockGrid (pipeline/map/block_grid.h) of
/// 16^3-cell blocks of float log-odds, NaN for an unknown cell.
class SparseLogOddsGrid {
 public:
  static constexpr int kBlockEdgeLog2 = 4;
  static constexpr int kBlockEdge = 1 << kBlockEdgeLog2;  ///< cells per block edge: 4096 cells, 16 KiB of log-odds
  static constexpr int kBlockCells = kBlockEdge * kBlockEdge * kBlockEdge;
  using Grid = BlockGrid<float, kBlockEdgeLog2>;

  explicit SparseLogOddsGrid(float resolution_m = 0.2f, rt::LogOddsParams params = {},
                             std::size_t memory_limit_bytes = kDefaultMapMemoryLimitBytes);

  float resolution_m() const { return resolution_m_; }
  const rt::LogOddsParams& params() const { return params_; }
  /// Lattice key of the cell containing p (floor(p / resolution)).
  Eigen::Vector3i key_of(const Eigen::Vector3f& p_W) const;
  Eigen::Vector3f center_of(const Eigen::Vector3i& key) const;

  /// Log-odds of a key, nullopt when unknown.
  std::optional<float> log_odds(const Eigen::Vector3i& key) const;
  /// Applies one update (hit if occupied, else miss; unknown starts at 0; clamped). Returns true if
  /// the stored log-odds changed (a newly known cell always counts as changed). Throws
  /// std::length_error when a new block would exceed the memory limit.
  bool update(const Eigen::Vector3i& key, bool occupied, float* new_log_odds = nullptr);

  std::size_t known_cells() const { return known_; }
  std::size_t block_count() const { return grid_.block_count(); }
  std::size_t memory_bytes() const { return grid_.memory_bytes(); }
  const Grid& grid() const { return grid_; }
  /// Calls f(key, log_odds) for every known cell (blocks in allocation order).
  template <class F>
  void for_each_known(F&& f) const {
    grid_.for_each_block([&](const Eigen::Vector3i& bkey, const Grid::Block& block) {
      for (int i = 0; i < kBlockCells; ++i) {
        const float l = block.cells[static_cast<std::size_t>(i)];
        if (l == l) f(Grid::cell_key(bkey, i), l);  // NaN: unknown
      }
    });
  }
  void clear();

 private:
  float resolution_m_;
  rt::LogOddsParams params_;
  Grid grid_;
  std::size_t known_ = 0;
};

struct OgMapConfig {
  float resolution_m = 0.2f;  ///< global map voxel; paper Sec. VI uses the local grid's 0.2 m
};

class OgMap {
 public:
  /// Rays are split at sensor.r_max_m and update cells with its inverse sensor model.
  explicit OgMap(const OgMapConfig& config = {}, const SensorModel& sensor = {});

  const OgMapConfig& config() const { return config_; }
  const SensorModel& sensor() const { return sensor_; }
  const SparseLogOddsGrid& global() const { return global_; }

  /// Ray traces a raw scan (scan_rays(frame, r_max)) into the global sparse grid, and into local
  /// (if given; its own lattice must match) over its whole extent, and returns the changeset: every
  /// global voxel whose log-odds changed in this scan, in ascending (z, y, x) key order.
  Changeset insert_scan(rt::Runtime& runtime, const Frame& frame, LocalGrid* local = nullptr);
  /// The same for rays already built (e.g. several scans in one batch, or a replay).
  Changeset insert_rays(rt::Runtime& runtime, const rt::RayBatch& rays, LocalGrid* local = nullptr);

  /// Bytes of a changeset on the wire body: 4 float32 per voxel (Sec. VI).
  static std::size_t payload_bytes(const Changeset& c) { return c.size() * 4 * sizeof(float); }
  void clear() { global_.clear(); }

 private:
  OgMapConfig config_;
  SensorModel sensor_;
  SparseLogOddsGrid global_;
  std::vector<std::uint32_t> marks_;
};

/// The dense window (on the world lattice at resolution_m) that covers a batch's rays after
/// max_range_m clipping (max_range_m <= 0: no clipping), with one cell of margin; used to trace
/// into sparse or bounded stores. dims are at least 1.
rt::GridSpec ray_window(const rt::RayBatch& batch, float resolution_m, float max_range_m);

}  // namespace gmmx
