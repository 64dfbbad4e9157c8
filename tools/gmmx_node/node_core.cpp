#include "tools/gmmx_node/node_core.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <Eigen/Eigenvalues>

#include "pipeline/io/input_limits.h"
#include "pipeline/map/link.h"
#include "pipeline/onboard/onboard.h"
#include "pipeline/ros/cloud_frame.h"
#include "runtime/runtime.h"

namespace gmmx::node {

struct NodeCore::Impl {
  rt::Runtime runtime;
  onboard::OnboardConfig config;
  std::unique_ptr<onboard::Onboard> robot;
  std::size_t scans = 0;
  bool planner = false;
  double plan_period_s = 1.0, path_step_s = 0.1;
  std::optional<double> last_plan_s;

  explicit Impl(rt::RuntimeOptions o) : runtime(o) {}
};

namespace {

rt::RuntimeOptions runtime_options(const NodeParams& p) {
  rt::RuntimeOptions o;
  o.backend = rt::parse_backend(p.backend);
  if (p.threads < 0) throw std::invalid_argument("parameter threads must be >= 0");
  o.threads = p.threads;
  return o;
}

onboard::OnboardConfig onboard_config(const NodeParams& p) {
  onboard::OnboardConfig c;
  c.seed = p.seed;
  c.sensor.r_max_m = p.r_max_m;
  c.mapping.windows = p.windows;
  c.mapping.components = p.components;
  c.grid.resolution_m = static_cast<float>(p.resolution_m);
  c.map.keyframe_half_extent_m = Eigen::Vector3d(p.keyframe_half_extent_m[0], p.keyframe_half_extent_m[1], p.keyframe_half_extent_m[2]);
  if (p.planner) {
    if (!(p.plan_period_s > 0.0) || !std::isfinite(p.plan_period_s))
      throw std::invalid_argument("parameter planner/period must be a positive number of seconds");
    if (!(p.path_step_s > 0.0) || !std::isfinite(p.path_step_s))
      throw std::invalid_argument("parameter planner/path_step must be a positive number of seconds");
    const Eigen::Vector3d lo(p.bounds_min[0], p.bounds_min[1], p.bounds_min[2]);
    const Eigen::Vector3d hi(p.bounds_max[0], p.bounds_max[1], p.bounds_max[2]);
    if (!lo.allFinite() || !hi.allFinite() || !(lo.array() < hi.array()).all())
      throw std::invalid_argument("parameters bounds_min and bounds_max must be finite with bounds_min < bounds_max "
                                  "(the planner's exploration bounds)");
    c.bounds = Box{lo.cast<float>(), hi.cast<float>()};
  } else {
    // The planner is off: the bounds only need to be valid.
    const auto lim = static_cast<float>(io::input_limits().max_coordinate_m);
    c.bounds = Box{Eigen::Vector3f::Constant(-lim), Eigen::Vector3f::Constant(lim)};
  }
  c.validate();
  return c;
}

}  // namespace

NodeCore::NodeCore(const NodeParams& params) : impl_(std::make_unique<Impl>(runtime_options(params))) {
  impl_->config = onboard_config(params);
  impl_->planner = params.planner;
  impl_->plan_period_s = params.plan_period_s;
  impl_->path_step_s = params.path_step_s;
}

NodeCore::~NodeCore() = default;

std::vector<KeyframeMessage> NodeCore::insert(const io::PointCloud2& cloud, const ros::RigidTransform& T) {
  Frame f = ros::cloud_frame(cloud, T);
  f.sequence = impl_->scans;
  if (!impl_->robot) impl_->robot = std::make_unique<onboard::Onboard>(impl_->runtime, impl_->config, f.T_W_S.translation());
  impl_->robot->insert(f);
  ++impl_->scans;
  std::vector<KeyframeMessage> out;
  for (auto& m : impl_->robot->take_outbox()) out.push_back({m.id, m.t, std::move(m.bytes)});
  return out;
}

std::optional<PlannedPath> NodeCore::plan(double stamp_s, const ros::RigidTransform& T) {
  if (!impl_->planner || !impl_->robot) return std::nullopt;
  if (impl_->last_plan_s && stamp_s - *impl_->last_plan_s < impl_->plan_period_s) return std::nullopt;
  impl_->last_plan_s = stamp_s;
  const Pose pose = ros::to_pose(T);
  const Eigen::Matrix3d R = pose.rotation();
  const planner::State start = planner::State::hover(pose.translation(), std::atan2(R(1, 0), R(0, 0)));
  const planner::PlanResult r = impl_->robot->plan(start);
  PlannedPath out;
  out.stamp_s = stamp_s;
  out.stopped = r.stopped;
  const double T_end = r.trajectory.duration_s();
  const auto steps = static_cast<std::size_t>(std::ceil(T_end / impl_->path_step_s - 1e-9));
  for (std::size_t i = 0; i <= steps; ++i) {
    const double t = std::min(T_end, static_cast<double>(i) * impl_->path_step_s);
    const planner::State s = r.trajectory.at(t);
    PathPose q;
    q.t = t;
    for (int a = 0; a < 3; ++a) q.position[a] = s.position[a];
    q.yaw = s.yaw;
    out.poses.push_back(q);
  }
  return out;
}

std::vector<Ellipsoid> NodeCore::occupied_ellipsoids() const {
  std::vector<Ellipsoid> out;
  if (!impl_->robot) return out;
  for (const Keyframe& kf : impl_->robot->gmm_map().keyframes())
    for (const GaussianComponent& c : kf.occupied.components) {
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(c.cov_mat().cast<double>());
      Eigen::Matrix3d R = es.eigenvectors();
      if (R.determinant() < 0) R.col(2) = -R.col(2);  // a rotation, not a reflection
      const Eigen::Quaterniond q(R);
      Ellipsoid e;
      e.keyframe = kf.id;
      for (int a = 0; a < 3; ++a) {
        e.center[a] = static_cast<double>(c.mean[a]);
        e.scale[a] = 2.0 * std::sqrt(std::max(0.0, es.eigenvalues()[a]));
      }
      e.q[0] = q.w();
      e.q[1] = q.x();
      e.q[2] = q.y();
      e.q[3] = q.z();
      e.weight = static_cast<double>(c.weight);
      out.push_back(e);
    }
  return out;
}

std::vector<float> NodeCore::occupied_cells() const {
  std::vector<float> out;
  if (!impl_->robot) return out;
  const GridView v = impl_->robot->local_grid().view();
  for (int z = 0; z < v.spec.dims.z(); ++z)
    for (int y = 0; y < v.spec.dims.y(); ++y)
      for (int x = 0; x < v.spec.dims.x(); ++x)
        if (v.classify(v.spec.linear(x, y, z)) == CellClass::Occupied) {
          const Eigen::Vector3f c = v.spec.center_of(x, y, z);
          out.insert(out.end(), {c.x(), c.y(), c.z()});
        }
  return out;
}

void NodeCore::save(const std::string& path) const {
  static const std::vector<Keyframe> none;
  link::save_map(path, impl_->robot ? impl_->robot->gmm_map().keyframes() : none);
}

std::size_t NodeCore::keyframes() const { return impl_->robot ? impl_->robot->gmm_map().size() : 0; }
std::size_t NodeCore::scans() const { return impl_->scans; }
std::string NodeCore::backend() const { return impl_->runtime.describe(); }

}  // namespace gmmx::node
