#pragma once
// Global frontier memory: gmmx's answer to the single-step planner's blind spot (docs/planner.md).
// The paper's frontier reward V = d(xi_0) - d(xi_tau) (Section V-B, Fig. 5c) uses the local grid's
// frontiers only. In 1500 s SubT runs that made both methods plateau: the local grid always holds
// frontiers the vehicle cannot clear (floor and ceiling out of the LiDAR's view, pockets behind
// walls), the Euclidean V pulls toward them through walls, and once everything inside the
// 20 x 20 x 12 m window is mapped the vehicle roams explored space. The memory keeps a coarse
// picture of the whole exploration region, folded in from the onboard local grid each planning
// round (so in MCG mode it holds nothing the GMM map did not give the robot; it is never
// transmitted), and gives the planner the geodesic distance through known space to the nearest
// frontier anywhere in the region.
//
// Coarse cells (default 0.4 m, 2 x 2 x 2 local cells at 0.2 m) are Unknown until a local cell inside
// them is observed; then Free if none of the observed local cells in them is occupied, Mixed if some
// are but at least as many are free, else Occupied; each fold overwrites the cells the local grid has
// observations for. A frontier is a Free coarse cell with an Unknown 6-neighbour (in x or y by
// default: see horizontal_only), both inside the bounds (a wall's surface cells are Mixed or
// Occupied, so the unseen rock behind them never makes one). Paths run through Free and Mixed cells:
// one stray occupied cell, which a GMM map's resampling leaves in open space now and then, does not
// cut a passage. Frontiers the vehicle has stayed within give_up_radius_m of for give_up_rounds
// planning rounds without clearing them are given up for good, and local frontier cells inside
// given-up coarse cells are dropped too, so that neither field can hold the vehicle at a spot it
// cannot improve.

#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/grid_view.h"
#include "pipeline/types.h"

namespace gmmx::planner {

/// Where the planner's frontier distance d(x) comes from.
enum class GlobalFrontierMode {
  Off,       ///< the paper's planner: local-grid frontiers only
  Fallback,  ///< local-grid frontiers when the grid has one; else the memory's global frontiers
  Always,    ///< the memory's geodesic field always (it holds the local frontiers too, coarsely)
};
GlobalFrontierMode parse_global_frontier_mode(const std::string& text);  ///< off|fallback|always; throws std::invalid_argument

struct FrontierMemoryConfig {
  GlobalFrontierMode mode = GlobalFrontierMode::Always;
  double resolution_m = 0.4;      ///< coarse cell edge
  double give_up_radius_m = 3.0;  ///< a frontier this close to the vehicle ...
  int give_up_rounds = 5;         ///< ... for this many planning rounds (1 s each by default) is given up
  /// Stall rule: when the distance to the nearest frontier has not fallen by stall_progress_m for
  /// stall_rounds rounds (the frontier is unreachable for the vehicle though the coarse cells connect:
  /// a gap narrower than its safety volume), the frontier cells within give_up_radius_m of the one it
  /// was heading for are given up.
  int stall_rounds = 20;
  double stall_progress_m = 0.5;
  /// Dijkstra edge cost factor into a Mixed cell or a cell with an Occupied or Mixed 26-neighbour:
  /// paths keep to the middle of passages, where the safety check lets the vehicle fly, without
  /// closing narrow ones.
  double wall_cost_factor = 3.0;
  /// The memory covers the bounds grown by this much on every side: frontiers lie inside the bounds,
  /// but the vehicle may fly outside them and must still find its way back. The planner raises it to
  /// its PlannerConfig::travel_margin_m.
  double margin_m = 2.0;
  double margin_z_m = 0.0;  ///< the same vertically (PlannerConfig::travel_margin_z_m)
  /// Frontiers need an Unknown neighbour in x or y. A LiDAR of +-15 deg and 5 m range never sees
  /// floor or ceiling more than 1.3 m below or above it, so cells with unknown space only above or
  /// below them are everywhere along a cave and cannot be cleared by flying toward them; the local
  /// CSQMI reward already pays for the altitude changes that see them. Frontiers toward unknown space
  /// sideways are where passages continue.
  bool horizontal_only = true;
  /// Frontiers may also lie in the margin around the bounds (for a planner with a travel margin,
  /// when parts of the bounds connect only through passages outside them).
  bool frontiers_in_margin = false;

  /// Throws std::invalid_argument naming the offending field.
  void validate() const;
};

class FrontierMemory {
 public:
  enum : std::uint8_t { kUnknown = 0, kFree = 1, kOccupied = 2, kMixed = 3 };

  explicit FrontierMemory(FrontierMemoryConfig config = {});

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

}  // namespace gmmx::planner
