#include "pipeline/map/scan_rays.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace gmmx {

void ScanRays::append(const Frame& frame, float r_max_m) {
  if (!(r_max_m > 0.0f) || !std::isfinite(r_max_m)) {
    throw std::invalid_argument("ScanRays: r_max_m must be finite and > 0, got " + std::to_string(r_max_m));
  }
  if (!frame.T_W_S.matrix().allFinite()) throw std::invalid_argument("ScanRays: non-finite sensor pose");
  const Eigen::Vector3d o = frame.T_W_S.translation();
  const Eigen::Matrix3d R = frame.T_W_S.linear();
  origins_m.insert(origins_m.end(), {static_cast<float>(o.x()), static_cast<float>(o.y()), static_cast<float>(o.z())});
  const double r_max = static_cast<double>(r_max_m);
  auto push = [&](const Eigen::Vector3d& p_S, bool occ) {
    const Eigen::Vector3d p_W = o + R * p_S;
    endpoints_m.insert(endpoints_m.end(), {static_cast<float>(p_W.x()), static_cast<float>(p_W.y()), static_cast<float>(p_W.z())});
    occupied.push_back(occ ? 1 : 0);
  };
  // Sec. IV-A split: returns inside the mapping range are hits, the rest free up to r_max.
  for (Eigen::Index i = 0; i < frame.points.cols(); ++i) {
    const Eigen::Vector3d p = frame.points.col(i).cast<double>();
    const double r = p.norm();
    if (!std::isfinite(r) || r <= 0.0) {
      ++dropped;
      continue;
    }
    if (r < r_max) {
      push(p, true);
    } else {
      push(p * (r_max / r), false);
    }
  }
  for (Eigen::Index i = 0; i < frame.no_return_dirs.cols(); ++i) {
    const Eigen::Vector3d d = frame.no_return_dirs.col(i).cast<double>();
    const double n = d.norm();
    if (!std::isfinite(n) || n <= 0.0) {
      ++dropped;
      continue;
    }
    push(d * (r_max / n), false);
  }
  if (occupied.size() > std::numeric_limits<std::uint32_t>::max()) throw std::length_error("ScanRays: too many rays");
  group_begin.push_back(static_cast<std::uint32_t>(occupied.size()));
}

rt::RayBatch ScanRays::batch() const {
  rt::RayBatch b;
  b.origins_m = origins_m;
  b.endpoints_m = endpoints_m;
  b.occupied = occupied;
  if (origins_m.size() / 3 + 1 == group_begin.size()) b.group_begin = group_begin;
  return b;
}

void ScanRays::clear() {
  origins_m.clear();
  endpoints_m.clear();
  occupied.clear();
  group_begin.assign(1, 0u);
  dropped = 0;
}

ScanRays scan_rays(const Frame& frame, float r_max_m) {
  ScanRays r;
  r.append(frame, r_max_m);
  return r;
}

Box ray_bounds(const rt::RayBatch& batch) {
  Box b;
  if (batch.ray_count() == 0) return b;
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
  Eigen::Vector3f hi = -lo;
  auto add = [&](std::span<const float> xyz) {
    for (std::size_t i = 0; i + 2 < xyz.size(); i += 3) {
      const Eigen::Vector3f p(xyz[i], xyz[i + 1], xyz[i + 2]);
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
  };
  add(batch.origins_m);
  add(batch.endpoints_m);
  b.min = lo;
  b.max = hi;
  return b;
}

}  // namespace gmmx
