#include "tools/gmmx_node/node_core.h"

#include <cmath>
#include <stdexcept>

#include <Eigen/Eigenvalues>

#include "pipeline/io/input_limits.h"
#include "pipeline/map/link.h"
#include "pipeline/onboard/onboard.h"
#include "runtime/runtime.h"

namespace gmmx::node {

struct NodeCore::Impl {
  rt::Runtime runtime;
  onboard::OnboardConfig config;
  std::unique_ptr<onboard::Onboard> robot;
  std::size_t scans = 0;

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
  // The planner is off: the bounds only need to be valid.
  const auto lim = static_cast<float>(io::input_limits().max_coordinate_m);
  c.bounds = Box{Eigen::Vector3f::Constant(-lim), Eigen::Vector3f::Constant(lim)};
  c.validate();
  return c;
}

}  // namespace

NodeCore::NodeCore(const NodeParams& params) : impl_(std::make_unique<Impl>(runtime_options(params))) {
  impl_->config = onboard_config(params);
}

NodeCore::~NodeCore() = default;

std::vector<KeyframeMessage> NodeCore::insert(const io::PointCloud2& cloud, const ros::RigidTransform& T) {
  char name[64];
  std::snprintf(name, sizeof name, " at %.9f s", cloud.stamp_s);
  io::DecodedCloud d = io::decode_pointcloud2(cloud, cloud.topic + name);
  Frame f;
  f.t = cloud.stamp_s;
  f.T_W_S = Pose::Identity();
  f.T_W_S.translate(Eigen::Vector3d(T.t[0], T.t[1], T.t[2]));
  f.T_W_S.rotate(Eigen::Quaterniond(T.q[0], T.q[1], T.q[2], T.q[3]).normalized());
  f.points = std::move(d.points);
  f.sequence = impl_->scans;
  if (!impl_->robot) impl_->robot = std::make_unique<onboard::Onboard>(impl_->runtime, impl_->config, f.T_W_S.translation());
  impl_->robot->insert(f);
  ++impl_->scans;
  std::vector<KeyframeMessage> out;
  for (auto& m : impl_->robot->take_outbox()) out.push_back({m.id, m.t, std::move(m.bytes)});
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
