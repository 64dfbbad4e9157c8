// The exploration planner (Algorithm 1, Eq. 9) on hand-made grids.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <vector>

#include <Random123/philox.h>
#include <gtest/gtest.h>

#include "pipeline/planner/planner.h"
#include "runtime/runtime.h"
#include "support/test_grid.h"
#include "support/test_support.h"

namespace gmmx::planner {
namespace {

// Backends compute the same float CSQMI; summed over 480 beams the totals agree to ~1e-4 relative.
constexpr double kScoreParityRelTol = 1e-3;

/// A known free corridor along x, walled in, with unknown space on one side (+y or -y).
TestGrid corridor(float unknown_side) {
  TestGrid g({80, 70, 20}, {-8.0f, -7.0f, -2.0f}, 0.2f);
  g.fill(CellClass::Occupied);
  g.paint({-6.0f, -3.5f, -1.0f}, {6.0f, 3.5f, 1.0f}, CellClass::Free);
  if (unknown_side > 0) g.paint({-6.0f, 3.5f, -1.0f}, {6.0f, 7.0f, 1.0f}, CellClass::Unknown);
  else g.paint({-6.0f, -7.0f, -1.0f}, {6.0f, -3.5f, 1.0f}, CellClass::Unknown);
  return g;
}

rt::Runtime cpu_runtime() {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = 2;
  return rt::Runtime(o);
}

/// Brute-force clearance check of a position against every occupied/unknown cell centre nearby: no
/// such centre inside the vehicle's spheroid of half span `radius` and half height `half_height`.
bool point_clear(const TestGrid& g, const Eigen::Vector3d& p, double radius, double half_height) {
  const GridView v = g.view();
  const Eigen::Vector3i c = g.spec.cell_of(p.cast<float>());
  if (!g.spec.in_bounds(c.x(), c.y(), c.z())) return false;
  const int reach = static_cast<int>(std::ceil(radius / static_cast<double>(g.spec.resolution_m))) + 1;
  for (int dz = -reach; dz <= reach; ++dz)
    for (int dy = -reach; dy <= reach; ++dy)
      for (int dx = -reach; dx <= reach; ++dx) {
        const int x = c.x() + dx, y = c.y() + dy, z = c.z() + dz;
        if (!g.spec.in_bounds(x, y, z)) continue;
        if (v.classify(g.spec.linear(x, y, z)) == CellClass::Free) continue;
        const Eigen::Vector3d d = g.spec.center_of(x, y, z).cast<double>() - p;
        if ((d.x() * d.x() + d.y() * d.y()) / (radius * radius) + d.z() * d.z() / (half_height * half_height) < 1.0)
          return false;
      }
  return true;
}

bool candidate_clear(const TestGrid& g, const Candidate& c, const PlannerConfig& cfg) {
  const double r = cfg.collision_radius_m, h = cfg.collision_half_height_m;
  for (double t = 0.0; t <= c.primitive.duration_s(); t += 0.01)
    if (!point_clear(g, c.primitive.at(t).position, r, h)) return false;
  for (double t = 0.0; t <= c.stopping_path_duration_s(); t += 0.01)
    if (!point_clear(g, c.stopping_path_position(t), r, h)) return false;
  return true;
}

TEST(Planner, TurnsTowardUnknownSpaceInAKnownCorridor) {
  auto runtime = cpu_runtime();
  Planner planner(runtime);
  for (float side : {1.0f, -1.0f}) {
    const TestGrid g = corridor(side);
    const State start = State::hover({0.0, 0.0, 0.0}, 0.0);
    const PlanResult r = planner.plan(g.view(), g.box(), start);
    ASSERT_FALSE(r.stopped);
    ASSERT_GE(r.chosen, 0);
    const Eigen::Vector3d end = r.trajectory.at(r.trajectory.duration_s()).position;
    EXPECT_GT(static_cast<double>(side) * end.y(), 0.5) << "side " << side << " chose library " << r.scores[static_cast<std::size_t>(r.chosen)].library_id
                                   << " omega " << r.scores[static_cast<std::size_t>(r.chosen)].action.omega_radps;
    EXPECT_GT(r.frontier_cells, 0u);
    if (std::getenv("GMMX_PLANNER_DEBUG"))
      for (std::size_t i = 0; i < r.scores.size(); ++i)
        if (r.scores[i].feasible) {
          const auto e = r.candidates[i].primitive.at(r.candidates[i].primitive.duration_s()).position;
          std::printf("lib %d idx %d vx %.2f vz %.2f w %.2f end (%.2f %.2f %.2f) I %.3f V %.3f obj %.3f\n", r.scores[i].library_id,
                      r.scores[i].index, r.scores[i].action.v_x_mps, r.scores[i].action.v_z_mps, r.scores[i].action.omega_radps,
                      e.x(), e.y(), e.z(), r.scores[i].information_nats, r.scores[i].frontier_reward_m, r.scores[i].objective);
        }
    // The choice is the argmax of Eq. (9) over the feasible candidates; infeasible ones score 0.
    const auto& best = r.scores[static_cast<std::size_t>(r.chosen)];
    EXPECT_NEAR(best.objective, best.information_nats + planner.config().alpha * best.frontier_reward_m, 1e-9);
    int feasible = 0;
    for (const auto& s : r.scores) {
      if (s.feasible) {
        ++feasible;
        EXPECT_LE(s.objective, best.objective);
      } else {
        EXPECT_EQ(s.information_nats, 0.0);
        EXPECT_EQ(s.frontier_reward_m, 0.0);
      }
    }
    EXPECT_GT(feasible, 3);
    EXPECT_LT(feasible, 67);  // the vertical and the long turning primitives hit the floor, ceiling or walls
  }
}

/// A walled passage along x (y, z in [-1.2, 1.2) x [-1, 1)) known free over x in [-6, 6), with
/// unknown space beyond both ends: frontiers at x = -6 and x = 6.
TestGrid open_ended_passage() {
  TestGrid g({80, 30, 20}, {-8.0f, -3.0f, -2.0f}, 0.2f);
  g.fill(CellClass::Occupied);
  g.paint({-8.0f, -1.2f, -1.0f}, {8.0f, 1.2f, 1.0f}, CellClass::Unknown);
  g.paint({-6.0f, -1.2f, -1.0f}, {6.0f, 1.2f, 1.0f}, CellClass::Free);
  return g;
}

TEST(Planner, NearestFrontierHeadsForTheCloserEndAndScoresProgressAlone) {
  auto runtime = cpu_runtime();
  const TestGrid g = open_ended_passage();
  for (const double x0 : {-2.0, 2.0}) {
    PlannerConfig cfg;
    cfg.objective = PlannerObjective::NearestFrontier;
    Planner planner(runtime, cfg);
    // Facing +x in both cases: from x0 = -2 the nearer end (4 m) is behind the vehicle.
    const State start = State::hover({x0, 0.0, 0.0}, 0.0);
    const PlanResult r = planner.plan(g.view(), g.box(), start);
    ASSERT_FALSE(r.stopped);
    ASSERT_TRUE(r.global_frontier);
    ASSERT_TRUE(r.target_frontier.has_value());
    const double side = x0 < 0.0 ? -1.0 : 1.0;
    // The nearer end's frontier cells lie in the last coarse column of the known passage.
    EXPECT_GT(side * static_cast<double>(r.target_frontier->x()), 5.5) << "target " << r.target_frontier->transpose();
    EXPECT_NEAR(r.start_frontier_distance_m, 6.0 - std::abs(x0), 0.8);
    const auto& best = r.scores[static_cast<std::size_t>(r.chosen)];
    EXPECT_GT(best.frontier_reward_m, 0.0);
    for (const auto& sc : r.scores) {
      EXPECT_EQ(sc.information_nats, 0.0) << "CSQMI is not computed";
      if (!sc.feasible) continue;
      EXPECT_EQ(sc.objective, sc.frontier_reward_m);
      EXPECT_LE(sc.objective, best.objective);
    }
    const Eigen::Vector3d end = r.trajectory.at(r.trajectory.duration_s()).position;
    EXPECT_GT(side * (end.x() - x0), 0.0) << "moves toward the nearer end";
  }
  // The baseline needs the memory's reachable distances.
  PlannerConfig bad;
  bad.objective = PlannerObjective::NearestFrontier;
  bad.global_frontiers.mode = GlobalFrontierMode::Off;
  EXPECT_THROW(Planner(runtime, bad), std::invalid_argument);
  EXPECT_EQ(parse_planner_objective("nearest-frontier"), PlannerObjective::NearestFrontier);
  EXPECT_EQ(to_string(parse_planner_objective("csqmi")), "csqmi");
  EXPECT_THROW(parse_planner_objective("yamauchi"), std::invalid_argument);
}

/// The SubT trap (subt-west, start 2: 1400 s of hovering): a known passage running along x whose
/// west end (x = -1) is closed, open to +y beyond a face of the bounds at y = 0.74, a wall at
/// y = -1.8, unknown space at the east end (x >= 6), and the vehicle at rest at the origin facing
/// 0.62 rad (north-east). Forward arcs leave the bounds or end too close to the wall, backward arcs
/// reach the west end: with Table I only the vertical primitives are feasible.
struct TrapPassage {
  TestGrid grid{{100, 40, 20}, {-10.0f, -4.0f, -2.0f}, 0.2f};
  Box bounds;
  TrapPassage() {
    grid.fill(CellClass::Occupied);
    grid.paint({-1.0f, -1.8f, -1.0f}, {9.0f, 3.0f, 1.0f}, CellClass::Free);
    grid.paint({6.0f, -1.8f, -1.0f}, {9.0f, 3.0f, 1.0f}, CellClass::Unknown);
    bounds = grid.box();
    bounds.max.y() = 0.74f;
  }
};

/// Plans `rounds` rounds on a fixed grid, following each plan for one replanning period; returns the
/// final state.
State follow_plans(Planner& planner, const TrapPassage& trap, State st, int rounds) {
  for (int round = 0; round < rounds; ++round) {
    const PlanResult r = planner.plan(trap.grid.view(), trap.bounds, st);
    st = r.trajectory.at(planner.config().primitives.replan_period_s);
  }
  return st;
}

TEST(Planner, TurnsInPlaceWhereNoArcIsFeasibleAndThenLeaves) {
  auto runtime = cpu_runtime();
  const TrapPassage trap;
  const State start = State::hover({0.0, 0.0, 0.0}, 0.62);
  {
    PlannerConfig cfg;
    cfg.primitives.libraries = table_one_libraries();
    Planner planner(runtime, cfg);
    const PlanResult r = planner.plan(trap.grid.view(), trap.bounds, start);
    ASSERT_GE(r.chosen, 0);
    for (std::size_t i = 0; i < r.scores.size(); ++i)
      if (r.scores[i].feasible) {
        EXPECT_EQ(r.scores[i].library_id, 5) << "candidate " << i;
      }
    const State end = follow_plans(planner, trap, start, 12);
    EXPECT_LT((end.position.head<2>() - start.position.head<2>()).norm(), 0.1) << "Table I alone escaped the trap";
  }
  // The default libraries: the vehicle turns in place (the turn ties with hovering, is listed before
  // it, and the tie goes to the first), and within a few rounds an arc along the passage toward the
  // unknown east end wins.
  PlannerConfig cfg;
  Planner planner(runtime, cfg);
  const PlanResult first = planner.plan(trap.grid.view(), trap.bounds, start);
  ASSERT_GE(first.chosen, 0);
  EXPECT_EQ(first.scores[static_cast<std::size_t>(first.chosen)].library_id, 6);
  double hover_objective = -1.0, turn_objective = -1.0;
  for (const auto& s : first.scores) {
    if (s.library_id == 5 && s.action.v_z_mps == 0.0) hover_objective = s.objective;
    if (s.library_id == 6 && s.feasible) turn_objective = std::max(turn_objective, s.objective);
  }
  EXPECT_EQ(turn_objective, hover_objective);  // same place, same I (the LiDAR sees 360 deg), V = 0
  const State end = follow_plans(planner, trap, start, 12);
  EXPECT_GT(end.position.x(), 2.0) << "the vehicle did not leave along the passage: at (" << end.position.transpose() << ")";
}

class PlannerSafety : public ::testing::TestWithParam<double> {};

// The oblate default (half height 0.25 m) and a sphere (half height = collision radius).
INSTANTIATE_TEST_SUITE_P(VehicleShapes, PlannerSafety, ::testing::Values(0.25, 0.5));

TEST_P(PlannerSafety, NeverReturnsAnActionThatComesCloserThanTheCollisionRadius) {
  auto runtime = cpu_runtime();
  PlannerConfig cfg;
  cfg.collision_half_height_m = GetParam();
  Planner planner(runtime, cfg);
  r123::Philox4x32 rng;
  for (unsigned trial = 0; trial < 4; ++trial) {
    TestGrid g({70, 70, 30}, {-7.0f, -7.0f, -3.0f}, 0.2f);
    g.fill(CellClass::Free);
    g.paint({-7.0f, -7.0f, -3.0f}, {7.0f, 7.0f, -2.0f}, CellClass::Occupied);  // floor
    // Random occupied pillars and unknown blocks.
    for (unsigned k = 0; k < 14; ++k) {
      const auto u = rng({{trial, k, 0, 0}}, {{77u, 1u}});
      const float x = -6.0f + 12.0f * static_cast<float>(u[0] >> 8) / 16777216.0f;
      const float y = -6.0f + 12.0f * static_cast<float>(u[1] >> 8) / 16777216.0f;
      if (std::hypot(x, y) < 1.5f) continue;  // keep the start clear
      const float w = 0.3f + 0.8f * static_cast<float>(u[2] >> 8) / 16777216.0f;
      g.paint({x - w, y - w, -3.0f}, {x + w, y + w, 3.0f}, (u[3] & 1u) ? CellClass::Occupied : CellClass::Unknown);
    }
    const State start = State::hover({0.0, 0.0, 0.0}, 0.3 * trial);
    const PlanResult r = planner.plan(g.view(), g.box(), start);
    int feasible = 0, infeasible = 0;
    for (std::size_t i = 0; i < r.candidates.size(); ++i) {
      if (r.scores[i].feasible) {
        ++feasible;
        EXPECT_TRUE(candidate_clear(g, r.candidates[i], cfg)) << "trial " << trial << " candidate " << i;
        EXPECT_GE(r.scores[i].min_clearance_m, cfg.collision_radius_m);
      } else {
        ++infeasible;
      }
    }
    EXPECT_GT(feasible, 0) << trial;
    EXPECT_GT(infeasible, 0) << trial;
    ASSERT_FALSE(r.stopped);
    EXPECT_TRUE(candidate_clear(g, r.candidates[static_cast<std::size_t>(r.chosen)], cfg));
  }
}

TEST(Planner, BacksAwayFromAnObstacleRevealedInsideItsSafetyVolume) {
  // A wall 0.6 m to the vehicle's left, inside the 0.5 m radius plus margin: without the escape rule
  // every path, hovering included, fails the full clearance and the vehicle would freeze.
  auto runtime = cpu_runtime();
  PlannerConfig cfg;
  Planner planner(runtime, cfg);
  TestGrid g({60, 60, 30}, {-6.0f, -6.0f, -3.0f}, 0.2f);
  g.fill(CellClass::Free);
  g.paint({-6.0f, 0.6f, -3.0f}, {6.0f, 1.0f, 3.0f}, CellClass::Occupied);
  const State start = State::hover({0.1, 0.1, 0.1}, 0.0);
  const DistanceField field = obstacle_distance(g.view(), rt::ThreadBudget(1), static_cast<float>(cfg.vertical_scale()));
  const double start_distance = static_cast<double>(field.at_world(start.position.cast<float>()));
  ASSERT_LT(start_distance, cfg.collision_radius_m + 0.2) << "the wall must be inside the safety volume";
  const PlanResult r = planner.plan(g.view(), g.box(), start);
  ASSERT_FALSE(r.stopped);
  for (std::size_t i = 0; i < r.candidates.size(); ++i) {
    if (!r.scores[i].feasible) continue;
    const Candidate& c = r.candidates[i];
    for (double t = 0.0; t <= c.primitive.duration_s(); t += 0.05)
      EXPECT_GE(static_cast<double>(field.at_world(c.primitive.at(t).position.cast<float>())) + 1e-6, start_distance - 0.5 * 0.2)
          << "candidate " << i << " comes closer than the vehicle already is";
  }
  const Eigen::Vector3d end = r.trajectory.at(r.trajectory.duration_s()).position;
  EXPECT_LT(end.y(), start.position.y()) << "it moves away from the wall";
}

TEST(Planner, StopsWhenNothingIsFeasible) {
  auto runtime = cpu_runtime();
  Planner planner(runtime);
  TestGrid g({40, 40, 20}, {-4.0f, -4.0f, -2.0f}, 0.2f);  // all unknown
  State start = State::hover({0.1, -0.2, 0.3}, 1.0);
  start.velocity = {0.5, 0.2, 0.0};
  const PlanResult r = planner.plan(g.view(), g.box(), start);
  EXPECT_TRUE(r.stopped);
  EXPECT_EQ(r.chosen, -1);
  ASSERT_EQ(r.scores.size(), 67u);
  for (const auto& s : r.scores) {
    EXPECT_FALSE(s.feasible);
    EXPECT_EQ(s.information_nats, 0.0);
    EXPECT_EQ(s.frontier_reward_m, 0.0);
  }
  EXPECT_LT((r.trajectory.at(0.0).position - start.position).norm(), 1e-12);
  EXPECT_LT((r.trajectory.at(0.0).velocity - start.velocity).norm(), 1e-12);
  EXPECT_LT(r.trajectory.derivative(1, r.trajectory.duration_s()).norm(), 1e-9);  // it stops
  // A start outside the grid is also infeasible everywhere (paths must stay in the grid).
  TestGrid free_grid({40, 40, 20}, {-4.0f, -4.0f, -2.0f}, 0.2f);
  free_grid.fill(CellClass::Free);
  EXPECT_TRUE(planner.plan(free_grid.view(), free_grid.box(), State::hover({50, 0, 0}, 0)).stopped);
}

TEST(Planner, NanLogOddsCountAsObstacles) {
  // A NaN cell in the corridor must not be treated as free space by the safety check.
  auto runtime = cpu_runtime();
  Planner planner(runtime);
  TestGrid g = corridor(1.0f);
  const State start = State::hover({0.0, 0.0, 0.0}, 0.0);
  const PlanResult before = planner.plan(g.view(), g.box(), start);
  ASSERT_FALSE(before.stopped);
  const Eigen::Vector3d end = before.trajectory.at(before.trajectory.duration_s()).position;
  const Eigen::Vector3i c = g.spec.cell_of(end.cast<float>());
  g.log_odds[g.spec.linear(c.x(), c.y(), c.z())] = NAN;
  const PlanResult after = planner.plan(g.view(), g.box(), start);
  EXPECT_FALSE(after.scores[static_cast<std::size_t>(before.chosen)].feasible);
  for (const auto& s : after.scores) EXPECT_TRUE(std::isfinite(s.objective));
}

TEST(Planner, RejectsBadInput) {
  auto runtime = cpu_runtime();
  PlannerConfig cfg;
  cfg.collision_radius_m = -1.0;
  EXPECT_THROW(Planner(runtime, cfg), std::invalid_argument);
  cfg = {};
  cfg.path_step_cells = 2.0;  // would skip cells
  EXPECT_THROW(Planner(runtime, cfg), std::invalid_argument);
  Planner planner(runtime);
  const TestGrid g = corridor(1.0f);
  State bad = State::hover({0, 0, 0}, 0);
  bad.yaw = NAN;
  EXPECT_THROW(planner.plan(g.view(), g.box(), bad), std::invalid_argument);
  GridView empty;
  EXPECT_THROW(planner.plan(empty, g.box(), State::hover({0, 0, 0}, 0)), std::invalid_argument);
}

class PlannerBackend : public ::testing::TestWithParam<test::BackendCase> {};

TEST_P(PlannerBackend, ScoresMatchTheCpuBackend) {
  auto cpu = cpu_runtime();
  rt::Runtime runtime(GetParam().options);
  for (auto metric : {FrontierMetric::Euclidean, FrontierMetric::Geodesic}) {
    PlannerConfig cfg;
    cfg.frontier_metric = metric;
    Planner a(cpu, cfg), b(runtime, cfg);
    const TestGrid g = corridor(1.0f);
    const State start = State::hover({-1.0, 0.5, 0.0}, 0.2);
    const PlanResult ra = a.plan(g.view(), g.box(), start), rb = b.plan(g.view(), g.box(), start);
    ASSERT_EQ(ra.scores.size(), rb.scores.size());
    for (std::size_t i = 0; i < ra.scores.size(); ++i) {
      EXPECT_EQ(ra.scores[i].feasible, rb.scores[i].feasible);
      EXPECT_NEAR(ra.scores[i].information_nats, rb.scores[i].information_nats,
                  kScoreParityRelTol * (1.0 + std::abs(ra.scores[i].information_nats)));
      EXPECT_DOUBLE_EQ(ra.scores[i].frontier_reward_m, rb.scores[i].frontier_reward_m);
    }
    EXPECT_EQ(ra.chosen, rb.chosen);
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, PlannerBackend, ::testing::ValuesIn(test::backend_cases()), test::backend_case_name);

}  // namespace
}  // namespace gmmx::planner
