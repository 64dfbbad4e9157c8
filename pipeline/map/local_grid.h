#pragma once
// The robot-centred local occupancy grid (Section IV-B, Fig. 4): a dense log-odds grid of fixed
// size that moves with the robot in whole cells. recenter() keeps the overlap of the old and new
// boxes b_t and b_{t+1} and reports the novel region b_{t+1} \ b_t as at most three disjoint boxes,
// which the reconstruction (pipeline/map, engineer "map") fills from the GMM submap by ray tracing.
//
// Cells lie on a fixed world lattice: cell boundaries are at lattice_anchor_m + k * resolution_m for
// integer k (the cell "key"), so a grid that moves keeps every cell's world position, and with the
// default anchor 0 the boundaries coincide with OctoMap's (its keys are centred at 0).

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/grid_view.h"
#include "pipeline/sensor_model.h"
#include "pipeline/types.h"
#include "runtime/raytrace.h"

namespace gmmx {

namespace rt {
class Runtime;
}

using rt::CellBox;

struct LocalGridConfig {
  Eigen::Vector3f size_m{20.0f, 20.0f, 12.0f};  ///< extent; paper Sec. VI: 20 m x 20 m x 12 m
  float resolution_m = 0.2f;                     ///< cell edge; paper Sec. VI
  /// World position of a lattice point (cell boundaries at anchor + k * resolution_m); 0 aligns the
  /// grid with OctoMap keys.
  Eigen::Vector3f lattice_anchor_m = Eigen::Vector3f::Zero();

  /// Cells per axis: round(size_m / resolution_m), at least 1.
  Eigen::Vector3i dims() const;
  /// Throws std::invalid_argument on non-positive/non-finite sizes or resolution, or more than 2^31
  /// cells.
  void validate(const std::string& path = "LocalGridConfig") const;
  /// The same without size_m (for grids that cover a given box).
  void validate_lattice(const std::string& path = "LocalGridConfig") const;
};

/// One box of b_{t+1} \ b_t after a recenter.
struct NovelBox {
  CellBox cells;  ///< local cell indices of the grid after the recenter, half-open
  CellBox keys;   ///< the same cells as global lattice keys
  Box world;      ///< the same region in world metres (cell boundaries)
};

class LocalGrid {
 public:
  /// A grid whose centre cell contains center_W (every cell unknown), updated with the inverse
  /// sensor model of `sensor`.
  explicit LocalGrid(const LocalGridConfig& config = {}, const SensorModel& sensor = {},
                     const Eigen::Vector3d& center_W = Eigen::Vector3d::Zero());

  /// A grid covering box (min corner snapped down, max corner up, to the lattice); config.size_m is
  /// ignored. For fixed-region grids (reference grids, evaluation). Throws on an empty/non-finite box.
  static LocalGrid covering(const Box& box, const LocalGridConfig& config = {}, const SensorModel& sensor = {});

  const LocalGridConfig& config() const { return config_; }
  const SensorModel& sensor() const { return sensor_; }
  const GridSpec& spec() const { return spec_; }
  /// Lattice key of local cell (0, 0, 0).
  const Eigen::Vector3i& origin_key() const { return origin_key_; }
  /// The local cell of center_W used by the last recenter (dims / 2 in each axis).
  Eigen::Vector3i center_cell() const { return spec_.dims / 2; }
  const rt::LogOddsParams& log_odds_params() const { return params_; }
  float occupied_threshold_log_odds() const { return occupied_threshold_; }

  /// Read-only view (its pointers stay valid; recenter shifts the cells in place).
  GridView view() const;
  std::span<float> log_odds() { return log_odds_; }
  std::span<const float> log_odds() const { return log_odds_; }
  std::span<std::uint8_t> observed() { return observed_; }
  std::span<const std::uint8_t> observed() const { return observed_; }
  rt::RayGridArrays arrays() { return {log_odds_.data(), observed_.data()}; }

  /// Lattice key of the cell containing world point p.
  Eigen::Vector3i key_of(const Eigen::Vector3f& p_W) const;
  /// World box of a local cell box.
  Box world_box(const CellBox& cells) const;

  /// Moves the grid so that its centre cell contains the new position: snaps to whole cells, keeps
  /// the overlap of b_t and b_{t+1} (one in-place memmove of the arrays: a whole-cell shift is a
  /// constant linear offset), resets the rest to unknown and returns the novel region
  /// b_{t+1} \ b_t as at most three disjoint non-empty boxes (Fig. 4b): first the cells
  /// outside b_t in x, then those inside in x but outside in y, then inside in x and y but outside in
  /// z. No move: empty. A move of more than the grid: one box, the whole grid. Throws
  /// std::invalid_argument on a non-finite position.
  std::vector<NovelBox> recenter(const Eigen::Vector3d& position_W);
  std::vector<NovelBox> recenter(const Pose& T_W_S) { return recenter(Eigen::Vector3d(T_W_S.translation())); }

  /// Ray traces a batch into the grid (runtime/raytrace.h semantics); boxes are local cell boxes
  /// (empty: the whole grid).
  rt::RaytraceStats insert(rt::Runtime& runtime, const rt::RayBatch& rays, std::span<const CellBox> boxes = {},
                           float max_range_m = -1.0f);
  /// The cells the last insert() traced, in lattice keys (the grid's box then). Valid until the next
  /// insert(); recenter(), clear() and the other updates do not change it.
  ScanTraversal last_traversal() const;

  /// Every cell unknown.
  void clear();
  /// Resets the cells of a local box to unknown.
  void clear(const CellBox& cells);

 private:
  LocalGrid(const LocalGridConfig& config, const SensorModel& sensor, const Eigen::Vector3i& dims,
            const Eigen::Vector3i& origin_key);
  void update_spec();

  LocalGridConfig config_;
  SensorModel sensor_;
  rt::LogOddsParams params_;
  float occupied_threshold_ = 0.0f;
  GridSpec spec_;
  Eigen::Vector3i origin_key_ = Eigen::Vector3i::Zero();
  std::vector<float> log_odds_;
  std::vector<std::uint8_t> observed_;
  std::vector<std::uint32_t> marks_;  // pass-1 mask of the last insert()
  Eigen::Vector3i marks_key0_ = Eigen::Vector3i::Zero();
  Eigen::Vector3i marks_dims_ = Eigen::Vector3i::Zero();
};

/// b_new \ b_old for two key boxes of equal or different size, as at most three disjoint boxes in the
/// slab order documented at LocalGrid::recenter (keys in, keys out). Exposed for tests and planners.
std::vector<CellBox> box_difference(const CellBox& b_new, const CellBox& b_old);

}  // namespace gmmx
