#pragma once
// Team coordination on the robot (docs/team.md, "Coordination"): after the planner has scored its
// candidates (Algorithm 1), the choice is redone with what the peers reported of themselves.
//  - Separation (hard): a candidate whose path, or its stopping path, comes within separation_m of a
//    peer's reported position is infeasible; so is one that comes within separation_m of the planned
//    path of a peer with a lower id (that peer has the right of way, so two robots never wait on each
//    other). A robot that is already closer than separation_m to a peer needs only not to come closer
//    (as the planner's own safety check does for obstacles), so it can move apart instead of freezing.
//  - Spreading (soft): a candidate whose endpoint lies within spread_radius_m of a peer's position or
//    goal loses spread_penalty_nats, falling linearly to 0 at spread_radius_m, so the robots do not
//    explore the same frontier.
// When no candidate is left, the result is the stopping primitive from the start, as the planner's.

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "pipeline/planner/planner.h"

namespace gmmx::onboard {

/// What a peer last reported of itself (world frame).
struct PeerState {
  std::uint32_t id = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  std::optional<Eigen::Vector3d> goal;  ///< the end of its chosen primitive
  std::vector<Eigen::Vector3d> path;    ///< its chosen primitive, sampled
};

struct CoordinationConfig {
  std::uint32_t self_id = 0;  ///< this robot's id (for the right of way)
  /// 2 m: four times the planner's collision radius, so two vehicles that each keep their
  /// collision radius from the map never come within a vehicle's span of each other, with margin
  /// for a peer's position being up to one state period old.
  double separation_m = 2.0;
  /// 8 m: beyond r_max (5 m) plus a primitive's reach, so two robots do not scan the same space.
  double spread_radius_m = 8.0;
  /// Penalty at distance 0, nats of the objective I + alpha V: the order of a fully unknown view's
  /// information, so it outweighs a nearby view but not the frontier reward of several metres.
  double spread_penalty_nats = 50.0;
  double path_step_s = 0.25;  ///< candidate paths are checked at this time step

  /// Throws std::invalid_argument naming the offending field.
  void validate() const;
};

/// What coordinate() changed.
struct CoordinationReport {
  std::size_t excluded = 0;  ///< feasible candidates made infeasible by the separation
  bool rechosen = false;     ///< the choice differs from the planner's
  bool stopped = false;      ///< no candidate was left
};

/// Redoes result's choice as described at the top of the file. `start` is the state planned from and
/// stop_duration_s the stopping primitive's duration (planner.primitives.stop_duration_s).
CoordinationReport coordinate(planner::PlanResult& result, const planner::State& start, std::span<const PeerState> peers,
                              const CoordinationConfig& config, double stop_duration_s);

}  // namespace gmmx::onboard
