#include "pipeline/planner/planner.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <limits>
#include <string>

#include "pipeline/field_check.h"
#include "pipeline/io/input_limits.h"
#include "runtime/timer.h"

namespace gmmx::planner {

PlannerObjective parse_planner_objective(const std::string& text) {
  if (text == "csqmi") return PlannerObjective::Csqmi;
  if (text == "nearest-frontier") return PlannerObjective::NearestFrontier;
  throw std::invalid_argument("unknown planner '" + text + "' (expected csqmi or nearest-frontier)");
}

std::string to_string(PlannerObjective objective) {
  return objective == PlannerObjective::NearestFrontier ? "nearest-frontier" : "csqmi";
}

void CsqmiConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.finite("step_m", step_m);  // <= 0: one cell
  f.positive("noise_sigma_m", noise_sigma_m);
  // The kernel's band ring (runtime/csqmi.h); <= 0: chosen from noise_sigma_m.
  f.integer("band_cells", band_cells, std::numeric_limits<int>::min(), rt::kCsqmiMaxBandCells);
}

void PlannerConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  primitives.validate(f.key("primitives"));
  if (objective != PlannerObjective::Csqmi && objective != PlannerObjective::NearestFrontier)
    f.fail("objective", "must be csqmi or nearest-frontier");
  if (objective == PlannerObjective::NearestFrontier && global_frontiers.mode == GlobalFrontierMode::Off)
    f.fail("objective", "nearest-frontier needs the global frontier memory (global_frontiers.mode is off)");
  f.non_negative("collision_radius_m", collision_radius_m);
  if (collision_radius_m > 0.0)
    f.in("collision_half_height_m", collision_half_height_m, 0.0, {"collision_radius_m", collision_radius_m}, "(]");
  else
    f.non_negative("collision_half_height_m", collision_half_height_m);
  f.non_negative("alpha", alpha);
  csqmi.validate(f.key("csqmi"));
  // +-inf are valid clamps (plain CSQMI); NaN is not.
  if (std::isnan(certain_free_log_odds)) f.fail("certain_free_log_odds", "must be a number or +-inf, got nan");
  if (std::isnan(certain_occupied_log_odds)) f.fail("certain_occupied_log_odds", "must be a number or +-inf, got nan");
  if (!(certain_free_log_odds < certain_occupied_log_odds))
    f.fail("certain_free_log_odds", "must be < certain_occupied_log_odds = " + io::short_number(certain_occupied_log_odds) +
                                        ", got " + io::short_number(certain_free_log_odds));
  f.integer("beam_elevations", beam_elevations, 1);
  f.integer("beam_azimuths", beam_azimuths, 1);
  f.in("beam_half_fov_rad", beam_half_fov_rad, 0.0, {"pi/2", 1.5707963}, "[)");
  f.in("path_step_cells", path_step_cells, 0.0, 1.0, "(]");  // <= 1: no cell is skipped
  f.in("travel_margin_m", travel_margin_m, 0.0, 1000.0);
  f.in("travel_margin_z_m", travel_margin_z_m, 0.0, 1000.0);
  global_frontiers.validate(f.key("global_frontiers"));
}

namespace {

/// Checks one trajectory t -> position(t) over [0, duration]: every sample in the grid (and bounds)
/// with obstacle distance >= required_m; tracks the smallest distance seen.
template <class PositionFn>
bool check_path(const DistanceField& obstacles, PositionFn&& position, double duration_s, double speed_bound_mps,
                double step_m, double required_m, const Box* bounds, double& min_distance) {
  const double speed = std::max(speed_bound_mps, 1e-9);
  const int samples = std::max(2, static_cast<int>(std::ceil(duration_s * speed / step_m)) + 1);
  for (int i = 0; i < samples; ++i) {
    const double t = duration_s * static_cast<double>(i) / static_cast<double>(samples - 1);
    const Eigen::Vector3f p = position(t).template cast<float>();
    if (bounds && !bounds->contains(p)) return false;
    const float d = obstacles.at_world(p);  // +inf outside the grid ...
    const Eigen::Vector3i c = obstacles.spec.cell_of(p);
    if (!obstacles.spec.in_bounds(c.x(), c.y(), c.z())) return false;  // ... which is not allowed
    min_distance = std::min(min_distance, static_cast<double>(d));
    if (static_cast<double>(d) < required_m) return false;
  }
  return true;
}

}  // namespace

double safety_margin_m(double resolution_m, double z_scale, double path_step_cells) {
  // Distances are between cell centres: a point is within sqrt(3)/2 res of its cell's centre, and a
  // point between two samples is within step/2 of one of them.
  // In an anisotropic field (z offsets count s times) the cell offset and the half step grow to
  // sqrt(1/4 + 1/4 + s^2/4) res and s step/2 (s >= 1); s = 1 gives the Euclidean margin.
  const double s = z_scale;
  return (std::sqrt(0.5 + 0.25 * s * s) + s * path_step_cells / 2.0) * resolution_m;
}

double safety_clearance(const DistanceField& obstacles, const Candidate& c, double collision_radius_m,
                        double path_step_cells, const Box* bounds) {
  if (obstacles.empty()) throw std::invalid_argument("safety_clearance: empty distance field");
  const double res = obstacles.spec.resolution_m;
  const double step_m = path_step_cells * res;
  const double margin = safety_margin_m(res, obstacles.z_scale, path_step_cells);
  // Escape: a scan can reveal an obstacle inside the safety volume of the vehicle where it already
  // stands (the stopping path was checked on the older map). No path could then keep the full
  // radius and the vehicle would freeze for good; instead accept paths that never come closer than
  // it already is, so it can back away. Not below the margin: a vehicle whose own cell is unknown or
  // occupied stays put.
  const double start_distance = obstacles.at_world(c.primitive.start().position.cast<float>());
  const double required = std::max(std::min(collision_radius_m + margin, start_distance), margin);
  double min_clearance = std::numeric_limits<double>::infinity();
  // Alg. 1 line 5: the primitive ...
  const bool path_ok = check_path(
      obstacles, [&](double t) { return Eigen::Vector3d(c.primitive.derivative(0, t).head<3>()); },
      c.primitive.duration_s(), c.primitive.max_speed_bound_mps(), step_m, required, bounds, min_clearance);
  if (!path_ok) return -1.0;
  // ... and its stopping primitive, which starts one planning round later.
  const bool stop_ok = check_path(
      obstacles, [&](double t) { return Eigen::Vector3d(c.stopping.derivative(0, t).head<3>()); },
      c.stopping.duration_s(), c.stopping.max_speed_bound_mps(), step_m, required, bounds, min_clearance);
  if (!stop_ok) return -1.0;
  return min_clearance - margin;  // guaranteed clearance to cell centres: >= collision_radius_m unless escaping
}

namespace {

/// The memory's configuration for a (validated) planner: it must cover wherever the vehicle may fly,
/// and, when paths are kept inside the bounds, no more: a geodesic path through the margin would pull
/// the vehicle against a face of the bounds it may not cross.
FrontierMemoryConfig memory_config(const PlannerConfig& c, const SensorModel& sensor) {
  FrontierMemoryConfig m = c.global_frontiers;
  m.view_range_m = sensor.r_max();  // the observability rule looks as far and as wide as the LiDAR
  m.view_half_fov_rad = c.beam_half_fov_rad;
  m.margin_m = c.keep_inside_bounds ? c.travel_margin_m : std::max(m.margin_m, c.travel_margin_m);
  m.margin_z_m = c.keep_inside_bounds ? c.travel_margin_z_m : std::max(m.margin_z_m, c.travel_margin_z_m);
  return m;
}

const PlannerConfig& validated(const PlannerConfig& c) {
  c.validate();
  return c;
}

}  // namespace

rt::CsqmiParams PlannerConfig::csqmi_params(const SensorModel& sensor) const {
  rt::CsqmiParams p;
  p.r_max_m = sensor.r_max();
  p.step_m = csqmi.step_m;
  p.noise_sigma_m = csqmi.noise_sigma_m;
  p.band_cells = csqmi.band_cells;
  p.certain_free_log_odds = certain_free_log_odds;
  p.certain_occupied_log_odds = certain_occupied_log_odds;
  return p;
}

Planner::Planner(rt::Runtime& runtime, PlannerConfig config, const SensorModel& sensor)
    : runtime_(runtime), config_(validated(config)), sensor_((sensor.validate(), sensor)), memory_(memory_config(config_, sensor_)) {
  beams_ = rt::lidar_beam_subset(config_.beam_elevations, config_.beam_azimuths,
                                 static_cast<float>(config_.beam_half_fov_rad));
}

void Planner::set_goal(const std::optional<Eigen::Vector3f>& goal) {
  if (goal && config_.global_frontiers.mode == GlobalFrontierMode::Off)
    throw std::invalid_argument("Planner::set_goal: flying to a goal needs the global frontier memory (it is off)");
  if (goal && !goal->allFinite()) throw std::invalid_argument("Planner::set_goal: goal is not finite");
  goal_ = goal;
}

void Planner::fold_into_memory(const GridView& grid, const Box& bounds) {
  if (config_.global_frontiers.mode != GlobalFrontierMode::Off) memory_.update(grid, bounds);
}

PlanResult Planner::plan(const GridView& grid, const Box& bounds, const State& start) {
  if (!start.finite()) throw std::invalid_argument("Planner::plan: start state is not finite");
  if (!bounds.min.allFinite() || !bounds.max.allFinite()) throw std::invalid_argument("Planner::plan: bounds not finite");
  rt::Profiler* profiler = &runtime_.profiler();
  const rt::ThreadBudget& budget = runtime_.threads();
  PlanResult result;
  {
    rt::ScopedTimer t(profiler, "planner.primitives");
    result.candidates = build_action_space(start, config_.primitives);
  }
  const std::size_t n = result.candidates.size();
  // d(x) is wanted at the start and the feasible endpoints; the memory's Dijkstra is given every
  // endpoint so that it can run before feasibility is known (the distances it settles do not depend
  // on the other targets).
  std::vector<Eigen::Vector3f> queries{start.position.cast<float>()};
  for (const Candidate& c : result.candidates)
    queries.push_back(c.primitive.derivative(0, c.primitive.duration_s()).head<3>().cast<float>());
  const bool use_memory = config_.global_frontiers.mode != GlobalFrontierMode::Off;
  const bool nearest_frontier = config_.objective == PlannerObjective::NearestFrontier;
  // Fallback: local frontiers first, the memory's when the start reaches none. Always: the memory's
  // geodesic field first, the local one when no remembered frontier is reachable.
  const bool memory_first = config_.global_frontiers.mode == GlobalFrontierMode::Always;
  std::vector<float> d_memory;
  // The memory's work is serial (fold, frontier set, Dijkstra); it runs as one task beside the
  // parallel EDT, safety checks and CSQMI, which touch nothing it does.
  auto memory_work = [&] {
    rt::ScopedTimer t(profiler, "planner.frontier_memory");
    memory_.update(grid, bounds);
    memory_.note_position(start.position.cast<float>());
    if (goal_)
      d_memory = memory_.distance_to(*goal_, queries);
    else if (memory_first)
      d_memory = memory_.distance_at(queries);
  };
  const Eigen::Vector3f margin(static_cast<float>(config_.travel_margin_m), static_cast<float>(config_.travel_margin_m),
                               static_cast<float>(config_.travel_margin_z_m));
  const Box travel{bounds.min - margin, bounds.max + margin};
  result.scores.resize(n);
  std::vector<std::size_t> feasible;
  auto grid_work = [&] {
    {
      rt::ScopedTimer t(profiler, "planner.obstacle_edt");
      // The check compares distances with at most collision_radius_m + margin: the field needs to be
      // exact only that far (a few cells), which a truncated transform gives much faster.
      const double reach = config_.collision_radius_m +
                           safety_margin_m(grid.spec.resolution_m, config_.vertical_scale(), config_.path_step_cells);
      obstacle_distance(grid, budget, obstacles_, obstacle_sites_, static_cast<float>(config_.vertical_scale()),
                        static_cast<float>(reach));
    }
    {
      rt::ScopedTimer t(profiler, "planner.frontiers");
      frontier_mask(grid, bounds, budget, frontiers_);
    }
    {
      rt::ScopedTimer t(profiler, "planner.safety");
      for (std::size_t i = 0; i < n; ++i) {
        const Candidate& c = result.candidates[i];
        CandidateScore& s = result.scores[i];
        s.library_id = c.library_id;
        s.index = c.index;
        s.action = c.action;
        s.min_clearance_m = safety_clearance(obstacles_, c, config_.collision_radius_m, config_.path_step_cells,
                                             config_.keep_inside_bounds ? &travel : nullptr);
        s.feasible = s.min_clearance_m >= 0.0;  // Alg. 1 line 5
        if (s.feasible) feasible.push_back(i);
      }
    }
    // Alg. 1 line 7: I at the endpoints of the feasible candidates. The beam subset spans 360 deg
    // of azimuth, as the LiDAR does, so the endpoint's yaw is left out (0): rotating the subset
    // would only shift its sampling phase, and endpoints at the same place that see the same
    // (hovering, turning in place) get the same I.
    if (!feasible.empty()) {
      std::vector<float> endpoints;
      endpoints.reserve(4 * feasible.size());
      for (std::size_t i : feasible) {
        const MotionPrimitive& p = result.candidates[i].primitive;
        const Eigen::Vector4d end = p.derivative(0, p.duration_s());
        for (int a = 0; a < 3; ++a) endpoints.push_back(static_cast<float>(end[a]));
        endpoints.push_back(0.0f);
      }
      const std::size_t cells = grid.spec.cell_count();
      const rt::CsqmiGrid cg{grid.spec, {grid.log_odds, cells}, {grid.observed, cells}};
      std::vector<double> info(feasible.size());
      if (!goal_ && !nearest_frontier) rt::csqmi(runtime_, cg, config_.csqmi_params(sensor_), endpoints, beams_, info);
      for (std::size_t k = 0; k < feasible.size(); ++k) result.scores[feasible[k]].information_nats = info[k];
    }
  };
  if (use_memory)
    budget.run_beside(memory_work, grid_work);
  else
    grid_work();
  if (use_memory) {
    memory_.drop_given_up(grid.spec, frontiers_);
    result.global_frontier_cells = memory_.frontier_count();
    result.frontiers_given_up = memory_.given_up_count();
  }
  result.frontier_cells = static_cast<std::size_t>(std::count(frontiers_.begin(), frontiers_.end(), std::uint8_t{1}));
  // Alg. 1 line 8: V = d(xi_0) - d(xi_tau); zero where either distance is unknown (no frontier, or a
  // geodesic field that does not reach the point). d is evaluated at the start and the endpoints
  // only (site_distance_at), not as a whole field.
  std::vector<float> d_frontier;
  {
    rt::ScopedTimer t(profiler, "planner.frontier_distance");

    if (goal_) {
      d_frontier = std::move(d_memory);
      result.to_goal = true;
    } else if (!memory_first) {
      d_frontier = site_distance_at(grid, frontiers_, config_.frontier_metric, queries, budget);
    }
    if (!goal_ && use_memory && (memory_first || !std::isfinite(d_frontier[0]))) {
      d_frontier = memory_first ? std::move(d_memory) : memory_.distance_at(queries);
      result.memory_frontier_distance_m = d_frontier[0];
      if (const auto f = memory_.nearest_frontier()) result.target_frontier = memory_.spec().center_of(f->x(), f->y(), f->z());
      memory_.note_progress(d_frontier[0]);
      result.global_frontier = true;
      if (memory_first && !std::isfinite(d_frontier[0])) {
        d_frontier = site_distance_at(grid, frontiers_, config_.frontier_metric, queries, budget);
        result.global_frontier = false;
      }
    }
    if (d_frontier.size() != queries.size()) throw std::logic_error("Planner::plan: frontier distances missing");
  }
  result.start_frontier_distance_m = d_frontier[0];
  const double d0 = result.start_frontier_distance_m;
  for (std::size_t k = 0; k < feasible.size(); ++k) {
    const std::size_t i = feasible[k];
    const double d1 = d_frontier[i + 1];
    CandidateScore& s = result.scores[i];
    s.frontier_reward_m = std::isfinite(d0) && std::isfinite(d1) ? d0 - d1 : 0.0;
    // Eq. (9); the nearest-frontier baseline follows V alone (I is 0 there, and alpha may be 0).
    s.objective = nearest_frontier ? s.frontier_reward_m : s.information_nats + config_.alpha * s.frontier_reward_m;
  }
  // Alg. 1 line 11 / Eq. (9): argmax over the feasible candidates; first wins ties (deterministic).
  for (std::size_t i : feasible)
    if (result.chosen < 0 || result.scores[i].objective > result.scores[static_cast<std::size_t>(result.chosen)].objective)
      result.chosen = static_cast<int>(i);
  if (result.chosen < 0) {
    result.stopped = true;
    result.trajectory = MotionPrimitive::stopping(start, config_.primitives.stop_duration_s);
  } else {
    result.trajectory = result.candidates[static_cast<std::size_t>(result.chosen)].primitive;
  }
  return result;
}

}  // namespace gmmx::planner
