#pragma once
// Forward-arc motion primitives (Section V-A, Eqs. 7-8, Table I; Yang et al. [25], Goel et al. [26]).
//
// A primitive holds an action a = [v_x, v_z, omega] (body frame: v_x along x_B, v_z along z_B, omega
// the yaw rate about z_B) for a duration T from the current differentially flat state. Its end
// velocity comes from forward propagation of unicycle kinematics (theta = psi_0 + omega T, end
// velocity [v_x cos theta, v_x sin theta, v_z], end yaw rate omega, Eq. 8), and each flat output
// (x, y, z, yaw) is an 8th-order polynomial in time whose start position..snap equal the current
// state (snap continuity), whose end velocity is the propagated one, whose end acceleration, jerk and
// snap are zero (Eq. 8), and whose end position is free. World frame: z up, yaw about +z from +x.
// Units: m, s, rad.

#include <string>
#include <vector>

#include <Eigen/Core>

namespace gmmx::planner {

/// Differentially flat multirotor state: position and yaw with their time derivatives up to snap.
struct State {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< m, world
  double yaw = 0.0;                                    ///< rad
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  ///< m/s
  double yaw_rate = 0.0;                               ///< rad/s
  Eigen::Vector3d acceleration = Eigen::Vector3d::Zero();
  double yaw_acceleration = 0.0;
  Eigen::Vector3d jerk = Eigen::Vector3d::Zero();
  double yaw_jerk = 0.0;
  Eigen::Vector3d snap = Eigen::Vector3d::Zero();
  double yaw_snap = 0.0;

  /// At rest at position p with yaw psi.
  static State hover(const Eigen::Vector3d& p, double psi);
  /// The k-th derivative (k = 0 position .. 4 snap) of the flat outputs (x, y, z, yaw).
  Eigen::Vector4d derivative(int k) const;
  void set_derivative(int k, const Eigen::Vector4d& d);
  /// True when every member is finite.
  bool finite() const;
};

/// Body-frame action (Eq. 7).
struct Action {
  double v_x_mps = 0.0;      ///< along x_B (negative: backwards, Table I MPLs 3-4)
  double v_z_mps = 0.0;      ///< along z_B (up)
  double omega_radps = 0.0;  ///< yaw rate about z_B
};

/// Eq. (8), first line: end velocity and yaw rate (vx, vy, vz, yaw rate) after holding `a` for T
/// seconds from yaw psi_0 under unicycle kinematics.
Eigen::Vector4d propagate_unicycle(double psi0_rad, const Action& a, double duration_s);

/// One snap-continuous 8th-order polynomial trajectory of the flat outputs.
class MotionPrimitive {
 public:
  MotionPrimitive() = default;
  /// The polynomial from `start` (position..snap) to end rate `end_rate` (vx, vy, vz, yaw rate) with
  /// zero end acceleration, jerk and snap after duration_s (Eq. 8). Throws std::invalid_argument on a
  /// non-finite input or a duration that is not positive.
  MotionPrimitive(const State& start, const Eigen::Vector4d& end_rate, double duration_s);

  /// Eq. (8): the forward arc of action a held for duration_s.
  static MotionPrimitive forward_arc(const State& start, const Action& a, double duration_s);
  /// The stopping primitive from `start`: end velocity and yaw rate zero (Fig. 5a, dashed).
  static MotionPrimitive stopping(const State& start, double duration_s);

  double duration_s() const { return duration_s_; }
  const State& start() const { return start_; }
  const Eigen::Vector4d& end_rate() const { return end_rate_; }

  /// The flat state at time t (s since the start). Before 0 it is the start state; after the
  /// duration the trajectory continues at its (constant) end velocity and yaw rate, which is
  /// consistent with its zero end acceleration, jerk and snap. Throws std::invalid_argument on NaN.
  State at(double t) const;
  /// The k-th derivative (0..4) of (x, y, z, yaw) at t, with the same conventions as at().
  Eigen::Vector4d derivative(int k, double t) const;

  /// An upper bound of the speed |(vx, vy, vz)| over [0, duration] from the convex hull property of
  /// the velocity polynomial's Bernstein control points (tight for primitives that start at rest).
  double max_speed_bound_mps() const;

  /// Coefficients of axis a (0..3) in normalised time u = t / T: q_a(u) = sum_k c(k, a) u^k.
  const Eigen::Matrix<double, 9, 4>& coefficients() const { return coeffs_; }

 private:
  State start_;
  Eigen::Vector4d end_rate_ = Eigen::Vector4d::Zero();
  double duration_s_ = 0.0;
  Eigen::Matrix<double, 9, 4> coeffs_ = Eigen::Matrix<double, 9, 4>::Zero();
};

/// One row of Table I: a motion primitive library (MPL).
struct LibrarySpec {
  int id = 1;                    ///< MPL ID of Table I
  double duration_factor = 1.0;  ///< duration = factor * tau (Table I: tau or 2 tau)
  double x_direction = 1.0;      ///< +1: along x_B, -1: along -x_B, 0: v_z only (MPL 5) or turning in place (MPL 6)
  int n_omega = 3;               ///< N_omega: yaw rates evenly spaced over [-Omega_max, Omega_max]
  int n_vz = 5;                  ///< N_z: vertical velocities evenly spaced over [-V_z,max, V_z,max]

  /// Throws std::invalid_argument "path.field: must be RANGE, got VALUE" (pipeline/field_check.h).
  void validate(const std::string& path = "LibrarySpec") const;
};

/// Table I of the paper: MPLs 1-4 (v_x for tau and 2 tau, forward and backward, 3 omega x 5 v_z) and
/// MPL 5 (v_z only, 5 primitives): 65 primitives.
std::vector<LibrarySpec> table_one_libraries();

/// gmmx's default: Table I plus MPL 6, turning in place at -Omega_max and +Omega_max for tau (2
/// primitives, 67 in all), listed before MPL 5. Every horizontal primitive of Table I moves along the
/// current heading, so a vehicle whose forward arcs leave the bounds and whose backward arcs reach a
/// wall can only climb, sink or hover (seen in the SubT cave: hovering for 1400 s against a face of
/// the bounds). Turning in place is as safe as hovering, and with a 360 deg LiDAR it sees the same
/// (the planner's CSQMI ignores the endpoint's yaw), so its objective ties with hovering's and, being
/// listed first, it wins the tie: a vehicle with nothing better to do turns, and the next round's
/// arcs point elsewhere.
std::vector<LibrarySpec> default_libraries();

struct PrimitiveLibraryConfig {
  double tau_s = 3.0;              ///< base duration tau: the paper's value for all experiments (Table I)
  double v_max_mps = 1.0;          ///< V_max bound on |(v_x, v_z)| (Eq. 7): a cautious cave-flight speed, 2 tau V_max stays within the 20 m local grid
  double v_x_mps = 1.0;            ///< nominal |v_x| of MPLs 1-4 before the V_max bound (full speed ahead)
  double v_z_max_mps = 0.5;        ///< extreme vertical velocity of the N_z discretisation: half V_max, the grid is only 12 m tall
  double omega_max_radps = 0.5;    ///< Omega_max (Eq. 7): 0.5 rad/s turns 86 deg over tau, a visible arc at the LiDAR's 5 m range
  double replan_period_s = 1.0;    ///< one planning round: the stopping primitive starts this long after the primitive (Sec. V-A)
  double stop_duration_s = 3.0;    ///< duration of a stopping primitive: tau, gentle braking from V_max (peak deceleration ~0.6 m/s^2)
  std::vector<LibrarySpec> libraries = default_libraries();

  /// Throws std::invalid_argument naming the offending field.
  void validate(const std::string& path = "PrimitiveLibraryConfig") const;
};

/// The actions of one library, with the V_max bound applied by scaling (v_x, v_z) down to norm V_max
/// (direction preserved) and |omega| <= Omega_max by construction.
std::vector<Action> library_actions(const LibrarySpec& lib, const PrimitiveLibraryConfig& cfg);

/// One candidate of the action space X_act: a primitive and its stopping primitive, which starts
/// replan_period_s after the primitive's start from the primitive's state there.
struct Candidate {
  int library_id = 0;  ///< Table I MPL ID
  int index = 0;       ///< index within its library
  Action action;
  MotionPrimitive primitive;
  MotionPrimitive stopping;
  double stop_offset_s = 0.0;  ///< when `stopping` starts, in the primitive's time

  /// Position on the stopping path: the primitive until stop_offset_s, then the stopping primitive.
  Eigen::Vector3d stopping_path_position(double t) const;
  double stopping_path_duration_s() const { return stop_offset_s + stopping.duration_s(); }
};

/// X_act from `start`: every library of cfg, in order (65 candidates with Table I, 67 by default).
std::vector<Candidate> build_action_space(const State& start, const PrimitiveLibraryConfig& cfg);

}  // namespace gmmx::planner
