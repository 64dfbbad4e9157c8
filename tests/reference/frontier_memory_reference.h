#pragma once
// The global frontier memory as a plain dense grid over the whole region (bounds plus margin): the
// reference the sparse pipeline/planner/frontier_memory.h is checked against. Same configuration,
// rules and Dijkstra (see that file); every fold rebuilds the frontier set by a pass over the grid
// and the wall flags over the folded box plus one cell. Limited to 64 M cells.

#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/grid_view.h"
#include "pipeline/planner/frontier_memory.h"
#include "pipeline/types.h"

namespace gmmx::reference {

using planner::FrontierMemoryConfig;

class DenseFrontierMemory {
 public:
  enum : std::uint8_t { kUnknown = 0, kFree = 1, kOccupied = 2, kMixed = 3 };

  explicit DenseFrontierMemory(FrontierMemoryConfig config = {});

  const FrontierMemoryConfig& config() const { return config_; }
  /// (Re)allocates the coarse grid over `bounds` plus margin_m, all Unknown. Throws std::invalid_argument on empty
  /// or non-finite bounds. update() calls it when the bounds change.
  void reset(const Box& bounds);
  bool initialised() const { return !state_.empty(); }

  /// Folds the local grid in (see the file comment); then recomputes the frontier set.
  void update(const GridView& local, const Box& bounds);
  /// Give-up accounting for one planning round with the vehicle at `position`.
  void note_position(const Eigen::Vector3f& position);
  /// Stall accounting for one planning round whose start was `distance_m` from the nearest frontier
  /// (the first query of the last distance_at call; +inf: none reachable).
  void note_progress(double distance_m);

  /// Geodesic distance (m) from each query point to the nearest live frontier through Free and Mixed
  /// coarse cells (26-connected, wall_cost_factor near walls); +inf where none is reachable or the
  /// point lies outside the region. A point in another cell takes the best passable 26-neighbour.
  /// Not thread-safe (it reuses scratch storage): one caller at a time, as the planner's rounds are.
  std::vector<float> distance_at(const std::vector<Eigen::Vector3f>& queries) const;
  /// The same distance to the coarse cell of `goal` instead of the frontiers (+inf everywhere when
  /// the goal lies outside the region): the field that flies the vehicle home.
  std::vector<float> distance_to(const Eigen::Vector3f& goal, const std::vector<Eigen::Vector3f>& queries) const;

  /// Clears local frontier cells whose coarse cell was given up (mask over local.spec's cells).
  void drop_given_up(const GridSpec& local, std::vector<std::uint8_t>& mask) const;

  const GridSpec& spec() const { return spec_; }
  const std::vector<std::uint8_t>& states() const { return state_; }
  const std::vector<std::uint8_t>& near_wall() const { return near_wall_; }
  const std::vector<std::uint8_t>& given_up() const { return given_up_; }
  std::size_t frontier_count() const { return frontiers_.size(); }
  std::size_t given_up_count() const { return given_up_count_; }
  /// Linear coarse indices of the live frontiers, ascending.
  const std::vector<std::size_t>& frontiers() const { return frontiers_; }

 private:
  void find_frontiers();
  std::vector<float> distance_from(const std::vector<std::size_t>& sources, const std::vector<Eigen::Vector3f>& queries) const;
  void update_walls(const Eigen::Vector3i& lo, const Eigen::Vector3i& hi);

  FrontierMemoryConfig config_;
  Box bounds_;
  GridSpec spec_;
  std::vector<std::uint8_t> state_;
  std::vector<std::uint16_t> near_rounds_;  ///< rounds a frontier cell spent near the vehicle
  std::vector<std::uint16_t> view_rounds_;  ///< rounds a frontier cell was in view geometry
  std::vector<std::uint8_t> given_up_;
  std::vector<std::uint8_t> near_wall_;  ///< Mixed, or an Occupied or Mixed cell among the 26 neighbours
  std::vector<std::uint8_t> wall_x_, wall_y_;  ///< update_walls' scratch (the x and xy dilations)
  std::size_t given_up_count_ = 0;
  std::vector<std::size_t> frontiers_;
  void give_up_around(std::size_t cell);

  mutable std::vector<float> dist_;           ///< distance_at's scratch, all +inf between calls
  mutable std::vector<std::uint8_t> target_;  ///< distance_at's target marks, all 0 between calls
  mutable std::vector<std::pair<float, std::uint32_t>> heap_;  ///< distance_at's priority queue
  mutable std::vector<std::uint32_t> source_;  ///< the frontier each reached cell's distance comes from
  mutable std::size_t nearest_ = SIZE_MAX;     ///< the frontier nearest to the last call's first query
  double best_distance_m_ = std::numeric_limits<double>::infinity();
  int stalled_rounds_ = 0;
  mutable std::vector<std::size_t> touched_;  ///< the cells it set
};

}  // namespace gmmx::reference
