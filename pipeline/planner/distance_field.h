#pragma once
// Distance fields over the local occupancy grid (Section V-B/V-C):
//  - the exact Euclidean distance transform (Felzenszwalb and Huttenlocher, "Distance Transforms of
//    Sampled Functions", ToC 2012: separable, O(n)) of the occupied-or-unknown cells, for the safety
//    check of Algorithm 1 line 5 [30];
//  - frontiers (free cells with an unknown 6-neighbour, inside the exploration bounds) and their
//    distance field d(x), for the reward V = d(xi_0) - d(xi_tau) (Fig. 5c) [14], either Euclidean
//    (the paper's [14]) or geodesic through known free space.
// All distances are between cell centres, in metres; cells farther than any site, or with no site
// at all, hold +infinity.

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/grid_view.h"
#include "pipeline/types.h"
#include "runtime/thread_budget.h"

namespace gmmx::planner {

inline constexpr float kInfiniteDistance = std::numeric_limits<float>::infinity();

/// Exact squared Euclidean distance, in cells^2, from every cell to the nearest cell with
/// sites[i] != 0 (dims.prod() values each, linear index ix + nx (iy + ny iz)). +inf everywhere when
/// there is no site. Three separable passes: z (two sweeps, SIMD across whole xy planes), then the
/// Felzenszwalb-Huttenlocher lower envelope of parabolas along x and along y, threaded over lines
/// within the budget. Throws std::invalid_argument on non-positive dims.
///
/// z_scale != 1 gives the anisotropic transform min over sites of dx^2 + dy^2 + (z_scale dz)^2 (still
/// exact: the metric stays separable), the distance for an oblate vehicle (see PlannerConfig).
/// Throws std::invalid_argument unless z_scale is finite and >= 1.
void squared_distance_transform(const std::uint8_t* sites, const Eigen::Vector3i& dims, float* out_d2_cells,
                                const rt::ThreadBudget& budget, float z_scale = 1.0f);

/// The same, exact only up to max_cells: values <= max_cells^2 are the exact squared distance, larger
/// ones are lower bounds of it (and > max_cells^2). The x and y passes take the minimum over offsets
/// |k| <= max_cells (SIMD along contiguous cells, O(n max_cells)) instead of the lower envelope: for
/// fields that are only compared with a short range, as the safety check is. Same results as
/// squared_distance_transform wherever it is <= max_cells^2 (the same float sums). Throws
/// std::invalid_argument as squared_distance_transform, or on max_cells < 0.
void truncated_squared_distance_transform(const std::uint8_t* sites, const Eigen::Vector3i& dims, float* out_d2_cells,
                                          const rt::ThreadBudget& budget, float z_scale, int max_cells);

/// A distance field over a grid's cells.
struct DistanceField {
  GridSpec spec;
  std::vector<float> distance_m;  ///< spec.cell_count() values, m
  /// Vertical offsets count z_scale times (1: Euclidean); see squared_distance_transform.
  float z_scale = 1.0f;
  /// Distances up to this are exact; larger values are lower bounds of the distance (+inf: exact everywhere).
  float exact_up_to_m = kInfiniteDistance;

  bool empty() const { return distance_m.empty(); }
  float at(std::size_t i) const { return distance_m[i]; }
  /// Distance at the cell containing world point p; +inf outside the grid.
  float at_world(const Eigen::Vector3f& p) const;
};

/// Euclidean distance (m) to the nearest cell that is occupied or unknown (the safety field); with
/// z_scale > 1 the anisotropic distance sqrt(dx^2 + dy^2 + (z_scale dz)^2).
DistanceField obstacle_distance(const GridView& grid, const rt::ThreadBudget& budget, float z_scale = 1.0f);
/// The same into `out`, reusing its storage and `sites_scratch` (no page faults on repeated calls).
/// A finite exact_up_to_m computes the field exact only up to that distance (rounded up to whole
/// cells; see truncated_squared_distance_transform and DistanceField::exact_up_to_m), much faster.
void obstacle_distance(const GridView& grid, const rt::ThreadBudget& budget, DistanceField& out,
                       std::vector<std::uint8_t>& sites_scratch, float z_scale = 1.0f,
                       float exact_up_to_m = kInfiniteDistance);

/// Frontier cells: known free, with at least one unknown 6-neighbour inside the grid, and the cell
/// centre inside `bounds`. Neighbours outside the grid do not count as unknown (the local grid's edge
/// is not a frontier: the robot recentres the grid as it moves). Returns a cell_count() mask.
std::vector<std::uint8_t> frontier_mask(const GridView& grid, const Box& bounds, const rt::ThreadBudget& budget);
/// The same into `mask` (resized to cell_count()).
void frontier_mask(const GridView& grid, const Box& bounds, const rt::ThreadBudget& budget, std::vector<std::uint8_t>& mask);

enum class FrontierMetric {
  Euclidean,  ///< straight-line distance to the nearest frontier cell (the paper's [14]); can pull through walls
  Geodesic,   ///< shortest 26-connected path through known free cells (sqrt(1|2|3) * res steps)
};
FrontierMetric parse_frontier_metric(const std::string& text);  ///< euclidean|geodesic; throws std::invalid_argument

/// Distance to the nearest site (mask != 0) in metres with the given metric. Geodesic distances are
/// +inf at cells that are not known free or cannot reach a site through free cells.
DistanceField site_distance(const GridView& grid, const std::vector<std::uint8_t>& sites, FrontierMetric metric,
                            const rt::ThreadBudget& budget);

/// The distances (m) that site_distance()'s field holds at the cells containing the query points
/// (+inf outside the grid), computed for the queries only: Euclidean by scanning the site list (or
/// the EDT when sites x queries exceeds 8 x cells), geodesic by Dijkstra stopped once every query
/// cell is settled. This is what the planner needs for V (a few dozen points).
std::vector<float> site_distance_at(const GridView& grid, const std::vector<std::uint8_t>& sites, FrontierMetric metric,
                                    const std::vector<Eigen::Vector3f>& queries, const rt::ThreadBudget& budget);

/// Geodesic distance from the sites through known free cells, Dijkstra on the 26-neighbourhood with
/// edge weights res * sqrt(|dx| + |dy| + |dz|). Sites must be free cells (others are ignored).
DistanceField geodesic_distance(const GridView& grid, const std::vector<std::uint8_t>& sites);

}  // namespace gmmx::planner
