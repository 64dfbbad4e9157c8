#include "pipeline/map/scan_rays.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace gmmx {

namespace {

constexpr std::uint8_t kDropped = 0, kOccupied = 1, kFree = 2;

/// Sec. IV-A split of a return: inside the mapping range a hit, else free up to r_max.
std::uint8_t classify_return(const Eigen::Vector3d& p, double r_max) {
  const double r = p.norm();
  if (!std::isfinite(r) || r <= 0.0) return kDropped;
  return r < r_max ? kOccupied : kFree;
}

std::uint8_t classify_direction(const Eigen::Vector3d& d) {
  const double n = d.norm();
  return (!std::isfinite(n) || n <= 0.0) ? kDropped : kFree;
}

}  // namespace

void ScanRays::append(const Frame& frame, float r_max_m) { append(frame, r_max_m, {}); }

void ScanRays::append(const Frame& frame, float r_max_m, std::span<const std::uint8_t> classes) {
  if (!(r_max_m > 0.0f) || !std::isfinite(r_max_m)) {
    throw std::invalid_argument("ScanRays: r_max_m must be finite and > 0, got " + std::to_string(r_max_m));
  }
  if (!frame.T_W_S.matrix().allFinite()) throw std::invalid_argument("ScanRays: non-finite sensor pose");
  const Eigen::Index n = frame.points.cols(), nd = frame.no_return_dirs.cols();
  if (!classes.empty() && classes.size() != static_cast<std::size_t>(n + nd))
    throw std::invalid_argument("ScanRays: " + std::to_string(classes.size()) + " split classes for " +
                                std::to_string(n + nd) + " returns and directions");
  const Eigen::Vector3d o = frame.T_W_S.translation();
  const Eigen::Matrix3d R = frame.T_W_S.linear();
  origins_m.insert(origins_m.end(), {static_cast<float>(o.x()), static_cast<float>(o.y()), static_cast<float>(o.z())});
  const double r_max = static_cast<double>(r_max_m);
  // Room for every entry up front, written through raw pointers; trimmed to the rays kept below.
  const std::size_t ray0 = occupied.size(), most = static_cast<std::size_t>(n + nd);
  endpoints_m.resize(3 * (ray0 + most));
  occupied.resize(ray0 + most);
  float* ep = endpoints_m.data() + 3 * ray0;
  std::uint8_t* oc = occupied.data() + ray0;
  auto push = [&](const Eigen::Vector3d& p_S, bool occ) {
    const Eigen::Vector3d p_W = o + R * p_S;
    ep[0] = static_cast<float>(p_W.x());
    ep[1] = static_cast<float>(p_W.y());
    ep[2] = static_cast<float>(p_W.z());
    ep += 3;
    *oc++ = occ ? 1 : 0;
  };
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d p = frame.points.col(i).cast<double>();
    const std::uint8_t c = classes.empty() ? classify_return(p, r_max) : classes[static_cast<std::size_t>(i)];
    if (c == kOccupied) {
      push(p, true);
    } else if (c == kFree) {
      push(p * (r_max / p.norm()), false);
    } else {
      ++dropped;
    }
  }
  for (Eigen::Index i = 0; i < nd; ++i) {
    const Eigen::Vector3d d = frame.no_return_dirs.col(i).cast<double>();
    const std::uint8_t c = classes.empty() ? classify_direction(d) : classes[static_cast<std::size_t>(n + i)];
    if (c == kDropped) {
      ++dropped;
      continue;
    }
    push(d * (r_max / d.norm()), false);
  }
  const std::size_t kept = static_cast<std::size_t>(oc - occupied.data());
  occupied.resize(kept);
  endpoints_m.resize(3 * kept);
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
