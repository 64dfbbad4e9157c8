// Forward-arc motion primitives (Section V-A, Eqs. 7-8, Table I).
#include <cmath>
#include <numbers>

#include <gtest/gtest.h>

#include "pipeline/planner/motion_primitive.h"

namespace gmmx::planner {
namespace {

// Double-precision polynomial evaluation of well-scaled 9-coefficient polynomials (values O(1..100)).
constexpr double kPolyTol = 1e-9;
// Start continuity is checked at t = kEps, where the k-th derivative differs from its start value by
// about the (k+1)-th derivative times kEps.
constexpr double kEps = 1e-7;
constexpr double kContinuityTol = 1e-4;

State busy_state() {
  State s;
  s.position = {1.0, -2.0, 0.5};
  s.yaw = 0.7;
  s.velocity = {0.4, -0.3, 0.1};
  s.yaw_rate = 0.2;
  s.acceleration = {0.3, 0.2, -0.1};
  s.yaw_acceleration = -0.1;
  s.jerk = {-0.2, 0.1, 0.05};
  s.yaw_jerk = 0.05;
  s.snap = {0.1, -0.05, 0.02};
  s.yaw_snap = -0.02;
  return s;
}

TEST(MotionPrimitive, StartStateIsMatchedUpToSnap) {
  const State s = busy_state();
  const auto p = MotionPrimitive::forward_arc(s, {1.0, 0.2, 0.3}, 3.0);
  for (int k = 0; k <= 4; ++k) {
    const Eigen::Vector4d right = p.derivative(k, kEps);  // inside the polynomial
    EXPECT_LT((right - s.derivative(k)).cwiseAbs().maxCoeff(), kContinuityTol) << "derivative " << k;
    // and the polynomial's own value at u = 0 (coefficients c_k = T^k d_k / k!)
    double fact = 1.0;
    for (int i = 2; i <= k; ++i) fact *= i;
    const Eigen::Vector4d c = p.coefficients().row(k).transpose() * fact / std::pow(3.0, k);
    EXPECT_LT((c - s.derivative(k)).cwiseAbs().maxCoeff(), kPolyTol) << "coefficient " << k;
  }
}

TEST(MotionPrimitive, EndVelocityIsTheUnicyclePropagationAndHigherDerivativesVanish) {
  const State s = busy_state();
  for (const Action a : {Action{1.0, 0.0, 0.5}, Action{-0.8, 0.3, -0.4}, Action{0.0, -0.5, 0.0}, Action{0.6, 0.2, 0.0}}) {
    for (double T : {3.0, 6.0}) {
      const auto p = MotionPrimitive::forward_arc(s, a, T);
      const double theta = s.yaw + a.omega_radps * T;  // Eq. (8)
      const Eigen::Vector4d expected(a.v_x_mps * std::cos(theta), a.v_x_mps * std::sin(theta), a.v_z_mps, a.omega_radps);
      EXPECT_LT((p.derivative(1, T) - expected).cwiseAbs().maxCoeff(), kPolyTol);
      EXPECT_LT((propagate_unicycle(s.yaw, a, T) - expected).cwiseAbs().maxCoeff(), 1e-15);
      for (int k = 2; k <= 4; ++k) EXPECT_LT(p.derivative(k, T).cwiseAbs().maxCoeff(), kPolyTol) << k;
      // continuous into the constant-velocity continuation after T
      EXPECT_LT((p.derivative(0, T + 1e-9) - p.derivative(0, T)).norm(), 1e-8);
      EXPECT_LT((p.derivative(1, T + 0.5) - expected).norm(), 1e-12);
      EXPECT_LT((p.at(T + 2.0).position - (p.at(T).position + 2.0 * expected.head<3>())).norm(), 1e-9);
    }
  }
}

TEST(MotionPrimitive, DerivativesAreConsistentWithFiniteDifferences) {
  const auto p = MotionPrimitive::forward_arc(busy_state(), {1.0, 0.3, 0.4}, 3.0);
  const double h = 1e-5;
  for (double t : {0.3, 1.2, 2.7})
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector4d fd = (p.derivative(k, t + h) - p.derivative(k, t - h)) / (2 * h);
      EXPECT_LT((fd - p.derivative(k + 1, t)).cwiseAbs().maxCoeff(), 1e-5) << "t " << t << " k " << k;
    }
}

TEST(MotionPrimitive, StraightLineLimitAsOmegaGoesToZero) {
  const State s = State::hover({0.0, 0.0, 1.0}, 0.4);
  const auto straight = MotionPrimitive::forward_arc(s, {1.0, 0.0, 0.0}, 3.0);
  const Eigen::Vector3d heading(std::cos(0.4), std::sin(0.4), 0.0);
  for (double t = 0.0; t <= 3.0; t += 0.25) {
    const Eigen::Vector3d d = straight.at(t).position - s.position;
    EXPECT_LT((d - d.dot(heading) * heading).norm(), 1e-12) << t;  // on the heading line
  }
  double previous = 1e9;
  for (double w : {1e-1, 1e-2, 1e-3, 1e-4, 1e-6}) {
    const auto arc = MotionPrimitive::forward_arc(s, {1.0, 0.0, w}, 3.0);
    double dev = 0.0;
    for (double t = 0.0; t <= 3.0; t += 0.1) dev = std::max(dev, (arc.at(t).position - straight.at(t).position).norm());
    EXPECT_LT(dev, previous);
    EXPECT_LT(dev, 3.0 * w * 3.0);  // O(omega): lateral offset ~ v T^2 omega
    previous = dev;
  }
  EXPECT_LT(previous, 1e-5);
}

TEST(MotionPrimitive, ArcsTurnTheRightWay) {
  const State s = State::hover({0.0, 0.0, 0.0}, 0.0);
  EXPECT_GT(MotionPrimitive::forward_arc(s, {1.0, 0.0, 0.5}, 3.0).at(3.0).position.y(), 0.3);   // left turn
  EXPECT_LT(MotionPrimitive::forward_arc(s, {1.0, 0.0, -0.5}, 3.0).at(3.0).position.y(), -0.3); // right turn
  EXPECT_LT(MotionPrimitive::forward_arc(s, {-1.0, 0.0, 0.0}, 3.0).at(3.0).position.x(), -0.5); // backwards
  EXPECT_GT(MotionPrimitive::forward_arc(s, {0.0, 0.5, 0.0}, 3.0).at(3.0).position.z(), 0.3);   // climb
  EXPECT_NEAR(MotionPrimitive::forward_arc(s, {1.0, 0.0, 0.5}, 3.0).at(3.0).yaw_rate, 0.5, kPolyTol);
}

TEST(ActionSpace, TableOneLibrariesWithBounds) {
  PrimitiveLibraryConfig cfg;
  cfg.libraries = table_one_libraries();
  const State s = State::hover({0.0, 0.0, 0.0}, 0.3);
  const auto cands = build_action_space(s, cfg);
  ASSERT_EQ(cands.size(), 65u);
  int per_lib[6] = {0, 0, 0, 0, 0, 0};
  for (const auto& c : cands) {
    ++per_lib[c.library_id];
    EXPECT_LE(std::hypot(c.action.v_x_mps, c.action.v_z_mps), cfg.v_max_mps + 1e-12);  // Eq. (7)
    EXPECT_LE(std::abs(c.action.omega_radps), cfg.omega_max_radps + 1e-12);
    const double T = c.primitive.duration_s();
    EXPECT_DOUBLE_EQ(T, (c.library_id == 2 || c.library_id == 4 ? 2.0 : 1.0) * cfg.tau_s);
    if (c.library_id <= 2) {
      EXPECT_GT(c.action.v_x_mps, 0.0);
    }
    if (c.library_id == 3 || c.library_id == 4) {
      EXPECT_LT(c.action.v_x_mps, 0.0);
    }
    if (c.library_id == 5) {
      EXPECT_EQ(c.action.v_x_mps, 0.0);
      EXPECT_EQ(c.action.omega_radps, 0.0);
    }
    // From rest the speed stays within V_max along the whole primitive, and the Bernstein bound holds.
    double max_speed = 0.0;
    for (double t = 0.0; t <= T; t += T / 400) max_speed = std::max(max_speed, c.primitive.at(t).velocity.norm());
    EXPECT_LE(max_speed, cfg.v_max_mps + 1e-9);
    EXPECT_GE(c.primitive.max_speed_bound_mps(), max_speed - 1e-12);
    EXPECT_LE(c.primitive.max_speed_bound_mps(), cfg.v_max_mps + 1e-9);  // tight from rest
    // The stopping primitive continues the primitive after one planning round, snap-continuously.
    EXPECT_DOUBLE_EQ(c.stop_offset_s, cfg.replan_period_s);
    for (int k = 0; k <= 4; ++k)
      EXPECT_LT((c.stopping.start().derivative(k) - c.primitive.derivative(k, cfg.replan_period_s)).norm(), 1e-12);
    EXPECT_LT(c.stopping.derivative(1, c.stopping.duration_s()).norm(), kPolyTol);
    EXPECT_LT((c.stopping_path_position(cfg.replan_period_s + 1e-9) - c.primitive.at(cfg.replan_period_s).position).norm(), 1e-6);
  }
  EXPECT_EQ(per_lib[1], 15);
  EXPECT_EQ(per_lib[2], 15);
  EXPECT_EQ(per_lib[3], 15);
  EXPECT_EQ(per_lib[4], 15);
  EXPECT_EQ(per_lib[5], 5);
}

TEST(ActionSpace, DefaultLibrariesAddTurningInPlaceBeforeMplFive) {
  PrimitiveLibraryConfig cfg;  // default_libraries()
  const State s = State::hover({1.0, -2.0, 0.5}, 0.3);
  const auto cands = build_action_space(s, cfg);
  ASSERT_EQ(cands.size(), 67u);
  std::vector<int> order;
  for (const auto& c : cands)
    if (order.empty() || order.back() != c.library_id) order.push_back(c.library_id);
  EXPECT_EQ(order, (std::vector<int>{1, 2, 3, 4, 6, 5}));
  int turns = 0;
  for (const auto& c : cands) {
    if (c.library_id != 6) continue;
    ++turns;
    EXPECT_EQ(c.action.v_x_mps, 0.0);
    EXPECT_EQ(c.action.v_z_mps, 0.0);
    EXPECT_DOUBLE_EQ(std::abs(c.action.omega_radps), cfg.omega_max_radps);
    EXPECT_DOUBLE_EQ(c.primitive.duration_s(), cfg.tau_s);
    // From rest it stays where it is and turns: position fixed over the whole primitive, the end yaw
    // rate is omega, and the heading moves the way omega says.
    for (double t = 0.0; t <= c.primitive.duration_s(); t += 0.05)
      EXPECT_LT((c.primitive.at(t).position - s.position).norm(), 1e-9) << "t " << t;
    EXPECT_NEAR(c.primitive.at(c.primitive.duration_s()).yaw_rate, c.action.omega_radps, kPolyTol);
    EXPECT_GT((c.primitive.at(c.primitive.duration_s()).yaw - s.yaw) * c.action.omega_radps, 0.0);
  }
  EXPECT_EQ(turns, 2);
  EXPECT_LT(cands[60].action.omega_radps, 0.0);  // clockwise first
}

TEST(ActionSpace, SpeedBoundHoldsFromMovingStates) {
  const State s = busy_state();
  for (const auto& c : build_action_space(s, {})) {
    double max_speed = 0.0;
    const double T = c.primitive.duration_s();
    for (double t = 0.0; t <= T; t += T / 600) max_speed = std::max(max_speed, c.primitive.at(t).velocity.norm());
    EXPECT_GE(c.primitive.max_speed_bound_mps(), max_speed - 1e-12);
  }
}

TEST(MotionPrimitive, RejectsBadInput) {
  const State s = State::hover({0, 0, 0}, 0);
  EXPECT_THROW(MotionPrimitive::forward_arc(s, {NAN, 0, 0}, 3.0), std::invalid_argument);
  EXPECT_THROW(MotionPrimitive::forward_arc(s, {1, 0, 0}, 0.0), std::invalid_argument);
  EXPECT_THROW(MotionPrimitive::forward_arc(s, {1, 0, 0}, -1.0), std::invalid_argument);
  EXPECT_THROW(MotionPrimitive::forward_arc(s, {1, 0, 0}, INFINITY), std::invalid_argument);
  State bad = s;
  bad.jerk.x() = NAN;
  EXPECT_THROW(MotionPrimitive::forward_arc(bad, {1, 0, 0}, 3.0), std::invalid_argument);
  const auto p = MotionPrimitive::forward_arc(s, {1, 0, 0}, 3.0);
  EXPECT_THROW(p.at(NAN), std::invalid_argument);
  EXPECT_THROW(p.derivative(5, 1.0), std::invalid_argument);
  EXPECT_THROW(MotionPrimitive().at(1.0), std::logic_error);
  PrimitiveLibraryConfig cfg;
  cfg.tau_s = 0.0;
  EXPECT_THROW(build_action_space(s, cfg), std::invalid_argument);
  cfg = {};
  cfg.replan_period_s = 5.0;  // longer than the tau primitives
  EXPECT_THROW(build_action_space(s, cfg), std::invalid_argument);
  cfg = {};
  cfg.libraries.clear();
  EXPECT_THROW(build_action_space(s, cfg), std::invalid_argument);
}

}  // namespace
}  // namespace gmmx::planner
