#pragma once
// The information-theoretic exploration planner (Section V, Algorithm 1, Eq. 9): for every candidate
// of the action space X_act (Table I, with its stopping primitive), a safety check against the
// distance field of occupied-or-unknown space (line 5), then the local information reward I (CSQMI
// at the primitive's endpoint, line 7) and the frontier distance reward V = d(xi_0) - d(xi_tau)
// (line 8); the argmax of I + alpha V over the feasible candidates (Eq. 9), or the stopping
// primitive from the current state when none is feasible.

#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/map/grid_view.h"
#include "pipeline/planner/distance_field.h"
#include "pipeline/planner/frontier_memory.h"
#include "pipeline/planner/motion_primitive.h"
#include "pipeline/sensor_model.h"
#include "pipeline/types.h"
#include "runtime/csqmi.h"
#include "runtime/runtime.h"

namespace gmmx::planner {

/// CSQMI's beam sampling (runtime/csqmi.h's CsqmiParams without the beam length, which is the
/// sensor model's mapping range r_max, Sec. VI).
struct CsqmiConfig {
  float step_m = 0.0f;         ///< sample spacing along a beam; <= 0: one cell
  float noise_sigma_m = 0.1f;  ///< range noise s: half a 0.2 m cell, the grid's quantisation dominates the VLP-16's 3 cm
  int band_cells = 0;          ///< |j - l| truncation; <= 0: automatic (runtime/csqmi.h)

  /// Throws std::invalid_argument "path.field: must be RANGE, got VALUE" (pipeline/field_check.h).
  void validate(const std::string& path = "CsqmiConfig") const;
};

/// What the planner maximises over the feasible candidates.
enum class PlannerObjective {
  /// The paper's I + alpha V (Eq. 9): CSQMI at the endpoint plus frontier progress.
  Csqmi,
  /// The classical baseline (Yamauchi, "A Frontier-Based Approach for Autonomous Exploration",
  /// CIRA 1997): fly to the nearest reachable frontier. The objective is V alone, the progress
  /// along the frontier memory's geodesic field toward the frontier closest to the vehicle through
  /// known space, so the vehicle follows the shortest path to it; CSQMI is not computed. Same
  /// action space, safety check, give-up and completion rules as Csqmi. Needs the frontier memory.
  NearestFrontier,
};
PlannerObjective parse_planner_objective(const std::string& text);  ///< csqmi|nearest-frontier; throws std::invalid_argument
std::string to_string(PlannerObjective objective);

struct PlannerConfig {
  PlannerObjective objective = PlannerObjective::Csqmi;
  PrimitiveLibraryConfig primitives;  ///< Table I and the velocity bounds
  double collision_radius_m = 0.5;    ///< clearance to occupied/unknown cell centres: a ~0.6 m quadrotor's half span plus margin for tracking error
  /// The vehicle is an oblate spheroid of half span collision_radius_m and this half height: a
  /// multirotor is flat. The safety field then counts vertical offsets collision_radius_m /
  /// collision_half_height_m times (an exact anisotropic EDT). 0.25 m: the quadrotor's ~0.15 m half
  /// height plus margin. It also matters for the sensor: a +-15 deg LiDAR does not see the cells right
  /// above and below itself until it has moved away from them, and a spherical vehicle would have to
  /// see 2.7 m ahead at +-0.72 m before it could move at all. Equal to collision_radius_m: a sphere.
  double collision_half_height_m = 0.25;
  /// Frontier distance d(x) metric. Euclidean by default: it is the paper's field ([14], Fig. 5c) and
  /// an EDT costs ~1/20 of the geodesic Dijkstra on a 100x100x60 grid, which keeps the planning step
  /// within budget; Geodesic avoids the pull through cave walls and is the candidate to measure in
  /// full exploration runs.
  FrontierMetric frontier_metric = FrontierMetric::Euclidean;
  /// alpha of Eq. (9), nats per metre of frontier progress. The default beam subset gives I of the
  /// order of 10-100 nats at endpoints that look into unknown space and ~0 where everything visible
  /// is mapped; alpha = 10 makes 1 m of progress toward a frontier worth about as much as a tenth of
  /// a fully unknown view, so V decides once the local information is exhausted (the paper's purpose
  /// for V: avoid myopic decisions) without drowning I.
  double alpha = 10.0;
  CsqmiConfig csqmi;                  ///< s = 0.1 m, one-cell steps; beams of the sensor model's r_max
  /// For I, known cells at the map's log-odds clamps count as certain: a clamped cell cannot become
  /// more certain, so observing it yields no realisable information. Without this, CSQMI of free
  /// cells at OctoMap's clamp p = 0.1192 (~3 nats per 5 m beam) swamps that of unknown space and
  /// the planner prefers long views through mapped free space to unexplored space. Just inside
  /// OctoMap's clamps logit(0.1192) = -2.0 and logit(0.971) = 3.51; +-inf gives plain CSQMI.
  float certain_free_log_odds = -1.95f;
  float certain_occupied_log_odds = 3.45f;
  int beam_elevations = 8;            ///< beam subset: 8 of the VLP-16's 16 rings ...
  int beam_azimuths = 60;             ///< ... times 60 azimuths (every 6 deg): 480 beams, 1/60 of a sweep, enough to resolve a 0.2 m cell at 2 m
  double beam_half_fov_rad = 0.2617993877991494;  ///< +-15 deg, the VLP-16's vertical field of view
  double path_step_cells = 0.5;       ///< path samples at most this many cells apart (<= 1: no cell is skipped)
  /// Also require the paths to stay inside the exploration bounds grown by travel_margin_m (x, y)
  /// and travel_margin_z_m (z). On by default, margins 0: a world larger than its bounds otherwise
  /// draws the vehicle out toward unknown space that counts for nothing in the mission, and a mesh
  /// that is not watertight lets it leave the cave altogether. The SubT cave's shell is open: from
  /// subt-west's starts a flood fill at 0.4 m reaches 851 m^3 (starts 0, 1) and 570 m^3 (start 2) of
  /// interior inside the bounds, but 40,875 m^3, mostly outside the shell, within 10 m of them;
  /// earlier runs without the constraint spent most of their time outside the cave.
  bool keep_inside_bounds = true;
  double travel_margin_m = 0.0;
  double travel_margin_z_m = 0.0;
  /// Global frontier memory (gmmx's extension; pipeline/planner/frontier_memory.h): by default d(x)
  /// falls back to the geodesic distance to the nearest frontier of the whole region when the local
  /// grid has none, and frontiers the vehicle cannot clear are given up.
  FrontierMemoryConfig global_frontiers;

  /// Throws std::invalid_argument naming the offending field.
  void validate(const std::string& path = "PlannerConfig") const;
  /// z_scale of the safety field: collision_radius_m / collision_half_height_m (1 for a point vehicle).
  double vertical_scale() const { return collision_radius_m > 0.0 ? collision_radius_m / collision_half_height_m : 1.0; }
  /// The CSQMI kernel's parameters: csqmi's sampling, beams of sensor.r_max_m, the certainty clamps.
  rt::CsqmiParams csqmi_params(const SensorModel& sensor) const;
};

/// The scores of one candidate (Algorithm 1 lines 5-10).
struct CandidateScore {
  int library_id = 0;
  int index = 0;
  Action action;
  bool feasible = false;
  double information_nats = 0.0;   ///< I: CSQMI at the endpoint (0 if infeasible)
  double frontier_reward_m = 0.0;  ///< V = d(xi_0) - d(xi_tau) (0 if infeasible or no frontier)
  double objective = 0.0;          ///< I + alpha V (Eq. 9)
  /// Guaranteed clearance along both paths (safety_clearance), -1 if infeasible; the planner's safety
  /// field is exact only up to the clearance it requires, so a larger value is a lower bound.
  double min_clearance_m = 0.0;
};

struct PlanResult {
  MotionPrimitive trajectory;   ///< the chosen primitive, or the stopping primitive when `stopped`
  bool stopped = false;         ///< no feasible candidate
  int chosen = -1;              ///< index into candidates/scores; -1 when stopped
  std::vector<Candidate> candidates;
  std::vector<CandidateScore> scores;  ///< one per candidate, same order
  double start_frontier_distance_m = kInfiniteDistance;
  std::size_t frontier_cells = 0;         ///< local-grid frontier cells (after dropping given-up ones)
  bool global_frontier = false;           ///< d(x) came from the global frontier memory
  std::size_t global_frontier_cells = 0;  ///< live frontier cells of the memory (0 when it is off)
  std::size_t frontiers_given_up = 0;     ///< coarse frontier cells the memory has given up so far
  /// The memory's geodesic distance from the start to its nearest live frontier (+inf: none
  /// reachable; NaN when the memory is off or was not asked this round). The completion rule.
  double memory_frontier_distance_m = std::numeric_limits<double>::quiet_NaN();
  bool to_goal = false;                   ///< d(x) was the distance to the goal (set_goal), I was not scored
  /// Centre of the memory's frontier cell nearest to the start (the one d(xi_0) leads to), when
  /// d(x) came from the memory and one was reachable: the nearest-frontier planner's target.
  std::optional<Eigen::Vector3f> target_frontier;
};

/// The margin safety_clearance adds to collision_radius_m for a field of this resolution and z_scale.
double safety_margin_m(double resolution_m, double z_scale, double path_step_cells);

/// Algorithm 1 line 5. The path (the primitive over [0, T]) and the stopping path (the primitive
/// until the stopping primitive's start, then the stopping primitive) are sampled at most
/// path_step_cells * res apart (from a speed bound), every sample must lie in the grid (and in
/// `bounds` when given), and the obstacle distance at its cell must be at least
/// collision_radius + (sqrt(3)/2 + path_step_cells/2) res: the cell-centre field then guarantees a
/// clearance of collision_radius from every occupied or unknown cell centre for every point of the
/// continuous paths. With an anisotropic field (z_scale s > 1) distances are in its metric and the
/// margin becomes (sqrt(1/2 + s^2/4) + s path_step_cells/2) res: the spheroid of half span
/// collision_radius and half height collision_radius / s is clear. Returns that guaranteed clearance (>= collision_radius_m), or -1 when unsafe.
/// Escape: when the start itself is closer than that to an obstacle (a newer scan revealed it), the
/// requirement drops to the start's own distance (never below the margin), so paths that do not come
/// closer than the vehicle already is stay feasible and it can back away instead of freezing.
double safety_clearance(const DistanceField& obstacles, const Candidate& candidate, double collision_radius_m,
                        double path_step_cells, const Box* bounds = nullptr);

class Planner {
 public:
  /// CSQMI's beams are sensor.r_max_m long.
  explicit Planner(rt::Runtime& runtime, PlannerConfig config = {}, const SensorModel& sensor = {});

  /// One planning round from `start` on the local grid; frontiers are restricted to `bounds`.
  /// Throws std::invalid_argument on an invalid grid view or a non-finite state.
  PlanResult plan(const GridView& grid, const Box& bounds, const State& start);

  /// With a goal, d(x) is the memory's geodesic distance to the goal instead of to the frontiers and
  /// the objective is alpha V alone (CSQMI is not computed): the vehicle flies to the goal through
  /// known space. Needs the global frontier memory (throws std::invalid_argument when it is off).
  /// nullopt: back to exploring.
  void set_goal(const std::optional<Eigen::Vector3f>& goal);
  const std::optional<Eigen::Vector3f>& goal() const { return goal_; }

  const PlannerConfig& config() const { return config_; }
  /// The obstacle field and frontier mask of the last plan() (for plots and debugging; the frontier
  /// distance field itself is site_distance(grid, frontiers(), metric)).
  const DistanceField& obstacle_field() const { return obstacles_; }
  const std::vector<std::uint8_t>& frontiers() const { return frontiers_; }
  const FrontierMemory& frontier_memory() const { return memory_; }
  /// Folds a grid of space observed elsewhere (a peer's keyframe reconstructed on its own) into the
  /// frontier memory, as each round folds the local grid; nothing when the memory is off. Not
  /// concurrently with plan().
  void fold_into_memory(const GridView& grid, const Box& bounds);

 private:
  rt::Runtime& runtime_;
  PlannerConfig config_;
  SensorModel sensor_;
  std::vector<float> beams_;
  DistanceField obstacles_;
  std::vector<std::uint8_t> obstacle_sites_;
  std::vector<std::uint8_t> frontiers_;
  FrontierMemory memory_;
  std::optional<Eigen::Vector3f> goal_;
};

}  // namespace gmmx::planner
