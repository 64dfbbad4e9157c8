#include "pipeline/planner/motion_primitive.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

#include <Eigen/LU>

#include "pipeline/field_check.h"
#include "pipeline/io/input_limits.h"

namespace gmmx::planner {
namespace {

constexpr int kDegree = 8;

double falling_factorial(int k, int m) {  // k! / (k - m)!
  double r = 1.0;
  for (int i = 0; i < m; ++i) r *= static_cast<double>(k - i);
  return r;
}

double factorial(int k) { return falling_factorial(k, k); }

/// Inverse of the end-constraint matrix in normalised time: rows m = 1..4 (velocity..snap at u = 1),
/// columns k = 5..8 (the free coefficients), entries k! / (k - m)!. Constant, so inverted once.
const Eigen::Matrix4d& end_constraint_inverse() {
  static const Eigen::Matrix4d inv = [] {
    Eigen::Matrix4d m;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) m(r, c) = falling_factorial(c + 5, r + 1);
    return Eigen::Matrix4d(m.inverse());  // fixed-size cofactor inverse (no GEMM)
  }();
  return inv;
}

void require_finite(double v, const char* what) {
  if (!std::isfinite(v)) throw std::invalid_argument(std::string("motion primitive: ") + what + " is not finite");
}

}  // namespace

State State::hover(const Eigen::Vector3d& p, double psi) {
  State s;
  s.position = p;
  s.yaw = psi;
  return s;
}

Eigen::Vector4d State::derivative(int k) const {
  switch (k) {
    case 0: return {position.x(), position.y(), position.z(), yaw};
    case 1: return {velocity.x(), velocity.y(), velocity.z(), yaw_rate};
    case 2: return {acceleration.x(), acceleration.y(), acceleration.z(), yaw_acceleration};
    case 3: return {jerk.x(), jerk.y(), jerk.z(), yaw_jerk};
    case 4: return {snap.x(), snap.y(), snap.z(), yaw_snap};
    default: throw std::invalid_argument("State::derivative: order must be 0..4");
  }
}

void State::set_derivative(int k, const Eigen::Vector4d& d) {
  switch (k) {
    case 0: position = d.head<3>(); yaw = d[3]; break;
    case 1: velocity = d.head<3>(); yaw_rate = d[3]; break;
    case 2: acceleration = d.head<3>(); yaw_acceleration = d[3]; break;
    case 3: jerk = d.head<3>(); yaw_jerk = d[3]; break;
    case 4: snap = d.head<3>(); yaw_snap = d[3]; break;
    default: throw std::invalid_argument("State::set_derivative: order must be 0..4");
  }
}

bool State::finite() const {
  for (int k = 0; k <= 4; ++k)
    if (!derivative(k).allFinite()) return false;
  return true;
}

Eigen::Vector4d propagate_unicycle(double psi0_rad, const Action& a, double duration_s) {
  // Eq. (8): theta = psi_0 + omega T; xi_tau = [v_x cos theta, v_x sin theta, v_z, omega].
  const double theta = psi0_rad + a.omega_radps * duration_s;
  return {a.v_x_mps * std::cos(theta), a.v_x_mps * std::sin(theta), a.v_z_mps, a.omega_radps};
}

MotionPrimitive::MotionPrimitive(const State& start, const Eigen::Vector4d& end_rate, double duration_s)
    : start_(start), end_rate_(end_rate), duration_s_(duration_s) {
  if (!start.finite()) throw std::invalid_argument("motion primitive: start state is not finite");
  if (!end_rate.allFinite()) throw std::invalid_argument("motion primitive: end velocity is not finite");
  require_finite(duration_s, "duration");
  if (duration_s <= 0.0) throw std::invalid_argument("motion primitive: duration must be positive");
  const double T = duration_s;
  // Normalised time u = t / T: q(u) = p(u T), so q^(k)(u) = T^k p^(k)(t). Start constraints fix
  // c_0..c_4 (position..snap, snap continuity); Eq. (8) end constraints fix c_5..c_8.
  double tk = 1.0;
  for (int k = 0; k <= 4; ++k) {
    coeffs_.row(k) = (tk / factorial(k)) * start.derivative(k).transpose();
    tk *= T;
  }
  for (int axis = 0; axis < 4; ++axis) {
    Eigen::Vector4d rhs;
    for (int m = 1; m <= 4; ++m) {
      const double target = m == 1 ? T * end_rate[axis] : 0.0;  // Eq. (8): end accel, jerk, snap = 0
      double known = 0.0;
      for (int k = m; k <= 4; ++k) known += coeffs_(k, axis) * falling_factorial(k, m);
      rhs[m - 1] = target - known;
    }
    coeffs_.block<4, 1>(5, axis) = end_constraint_inverse() * rhs;
  }
}

MotionPrimitive MotionPrimitive::forward_arc(const State& start, const Action& a, double duration_s) {
  require_finite(a.v_x_mps, "v_x");
  require_finite(a.v_z_mps, "v_z");
  require_finite(a.omega_radps, "omega");
  require_finite(duration_s, "duration");
  if (!std::isfinite(start.yaw)) throw std::invalid_argument("motion primitive: start yaw is not finite");
  return MotionPrimitive(start, propagate_unicycle(start.yaw, a, duration_s), duration_s);
}

MotionPrimitive MotionPrimitive::stopping(const State& start, double duration_s) {
  return MotionPrimitive(start, Eigen::Vector4d::Zero(), duration_s);
}

Eigen::Vector4d MotionPrimitive::derivative(int k, double t) const {
  if (k < 0 || k > 4) throw std::invalid_argument("MotionPrimitive::derivative: order must be 0..4");
  if (std::isnan(t)) throw std::invalid_argument("MotionPrimitive: time is NaN");
  if (duration_s_ <= 0.0) throw std::logic_error("MotionPrimitive: evaluated before construction");
  if (t <= 0.0) return start_.derivative(k);
  if (t > duration_s_) {
    // Constant-velocity continuation (end acceleration, jerk and snap are zero).
    if (k == 0) return derivative(0, duration_s_) + (t - duration_s_) * end_rate_;
    if (k == 1) return end_rate_;
    return Eigen::Vector4d::Zero();
  }
  const double u = t / duration_s_;
  Eigen::Vector4d acc = Eigen::Vector4d::Zero();
  for (int i = kDegree; i >= k; --i) acc = acc * u + falling_factorial(i, k) * coeffs_.row(i).transpose();
  return acc / std::pow(duration_s_, k);
}

State MotionPrimitive::at(double t) const {
  State s;
  for (int k = 0; k <= 4; ++k) s.set_derivative(k, derivative(k, t));
  return s;
}

double MotionPrimitive::max_speed_bound_mps() const {
  // q'(u) = sum_{i=0}^{7} a_i u^i with a_i = (i + 1) c_{i+1}; its Bernstein control points are
  // b_j = sum_{i<=j} C(j, i) / C(7, i) a_i, and the curve lies in their convex hull.
  constexpr int n = kDegree - 1;
  auto binom = [](int a, int b) { return falling_factorial(a, b) / factorial(b); };
  double max_norm = 0.0;
  for (int j = 0; j <= n; ++j) {
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    for (int i = 0; i <= j; ++i)
      b += (binom(j, i) / binom(n, i)) * static_cast<double>(i + 1) * coeffs_.block<1, 3>(i + 1, 0).transpose();
    max_norm = std::max(max_norm, b.norm());
  }
  return max_norm / duration_s_;
}

std::vector<LibrarySpec> table_one_libraries() {
  // Table I: ID, duration, direction, N_omega, N_z.
  return {{1, 1.0, +1.0, 3, 5}, {2, 2.0, +1.0, 3, 5}, {3, 1.0, -1.0, 3, 5}, {4, 2.0, -1.0, 3, 5}, {5, 1.0, 0.0, 1, 5}};
}

std::vector<LibrarySpec> default_libraries() {
  std::vector<LibrarySpec> libs = table_one_libraries();
  libs.insert(libs.end() - 1, LibrarySpec{6, 1.0, 0.0, 2, 1});  // omega = -Omega_max, +Omega_max; v = 0
  return libs;
}

void LibrarySpec::validate(const std::string& path) const {
  const FieldCheck f(path);
  // id: a label (Table I's MPL ID), every value is valid.
  f.positive("duration_factor", duration_factor);
  f.in("x_direction", x_direction, -1.0, 1.0);
  f.integer("n_omega", n_omega, 1);
  f.integer("n_vz", n_vz, 1);
}

void PrimitiveLibraryConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.positive("tau_s", tau_s);
  f.positive("v_max_mps", v_max_mps);
  f.positive("stop_duration_s", stop_duration_s);
  f.non_negative("v_x_mps", v_x_mps);
  f.non_negative("v_z_max_mps", v_z_max_mps);
  f.non_negative("omega_max_radps", omega_max_radps);
  f.non_negative("replan_period_s", replan_period_s);
  if (libraries.empty()) f.fail("libraries", "must hold at least one library");
  for (std::size_t i = 0; i < libraries.size(); ++i) {
    const LibrarySpec& lib = libraries[i];
    const std::string key = FieldCheck::indexed("libraries", static_cast<Eigen::Index>(i));
    lib.validate(f.key(key));
    if (replan_period_s >= lib.duration_factor * tau_s)
      f.fail("replan_period_s", "must be shorter than every primitive: " + io::short_number(replan_period_s) +
                                    " s >= " + key + ".duration_factor x tau_s = " +
                                    io::short_number(lib.duration_factor * tau_s) + " s");
  }
}

std::vector<Action> library_actions(const LibrarySpec& lib, const PrimitiveLibraryConfig& cfg) {
  auto spaced = [](int n, double extreme, int i) {
    return n == 1 ? 0.0 : -extreme + 2.0 * extreme * static_cast<double>(i) / static_cast<double>(n - 1);
  };
  std::vector<Action> actions;
  actions.reserve(static_cast<std::size_t>(lib.n_omega * lib.n_vz));
  for (int j = 0; j < lib.n_omega; ++j)
    for (int k = 0; k < lib.n_vz; ++k) {
      Action a;
      a.omega_radps = spaced(lib.n_omega, cfg.omega_max_radps, j);
      a.v_x_mps = lib.x_direction * cfg.v_x_mps;
      a.v_z_mps = spaced(lib.n_vz, cfg.v_z_max_mps, k);
      const double norm = std::hypot(a.v_x_mps, a.v_z_mps);
      if (norm > cfg.v_max_mps) {  // Eq. (7): |v| <= V_max, direction kept
        a.v_x_mps *= cfg.v_max_mps / norm;
        a.v_z_mps *= cfg.v_max_mps / norm;
      }
      actions.push_back(a);
    }
  return actions;
}

Eigen::Vector3d Candidate::stopping_path_position(double t) const {
  if (t <= stop_offset_s) return primitive.derivative(0, t).head<3>();
  return stopping.derivative(0, t - stop_offset_s).head<3>();
}

std::vector<Candidate> build_action_space(const State& start, const PrimitiveLibraryConfig& cfg) {
  cfg.validate();
  if (!start.finite()) throw std::invalid_argument("build_action_space: start state is not finite");
  std::vector<Candidate> out;
  for (const auto& lib : cfg.libraries) {
    const double T = lib.duration_factor * cfg.tau_s;
    const auto actions = library_actions(lib, cfg);
    for (std::size_t i = 0; i < actions.size(); ++i) {
      Candidate c;
      c.library_id = lib.id;
      c.index = static_cast<int>(i);
      c.action = actions[i];
      c.primitive = MotionPrimitive::forward_arc(start, actions[i], T);
      // Stopping primitive one planning round later (Sec. V-A), from the primitive's state there.
      c.stop_offset_s = cfg.replan_period_s;
      c.stopping = MotionPrimitive::stopping(c.primitive.at(cfg.replan_period_s), cfg.stop_duration_s);
      out.push_back(std::move(c));
    }
  }
  return out;
}

}  // namespace gmmx::planner
