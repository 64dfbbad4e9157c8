#include "pipeline/mapping/synthetic_scan.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <vector>

#include "pipeline/random.h"

namespace gmmx::mapping {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// Exit distance of a ray starting inside the box [lo, hi] (the room's walls seen from inside).
double inside_box_exit(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& lo,
                       const Eigen::Vector3d& hi, int* axis) {
  double t = kInf;
  for (int a = 0; a < 3; ++a) {
    if (d[a] > 0.0) {
      const double ta = (hi[a] - o[a]) / d[a];
      if (ta < t) t = ta, *axis = a;
    } else if (d[a] < 0.0) {
      const double ta = (lo[a] - o[a]) / d[a];
      if (ta < t) t = ta, *axis = a;
    }
  }
  return t;
}

/// Entry distance of a ray from outside the box (slab method); inf if it misses.
double box_entry(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  double t0 = 0.0, t1 = kInf;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0) {
      if (o[a] < lo[a] || o[a] > hi[a]) return kInf;
      continue;
    }
    double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return kInf;
  }
  return t0 > 0.0 ? t0 : kInf;
}

/// First hit of a ray from outside on a vertical infinite cylinder; inf if none.
double cylinder_entry(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector2d& c, double r) {
  const double ox = o.x() - c.x(), oy = o.y() - c.y();
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a <= 0.0) return kInf;
  const double b = 2.0 * (ox * d.x() + oy * d.y());
  const double cc = ox * ox + oy * oy - r * r;
  const double disc = b * b - 4.0 * a * cc;
  if (disc < 0.0) return kInf;
  const double t = (-b - std::sqrt(disc)) / (2.0 * a);
  return t > 0.0 ? t : kInf;
}

/// Standard normal from Philox (Box-Muller on two 32-bit uniforms in (0, 1]).
double normal(std::uint64_t seed, std::uint64_t index) {
  const auto r = random::philox(static_cast<std::uint32_t>(index), static_cast<std::uint32_t>(index >> 32), 0x5ca9u, 0u, seed);
  return random::box_muller(random::uniform32_nonzero(r[0]), random::uniform32(r[1]))[0];
}

}  // namespace

Frame synthetic_scan(const SyntheticScanConfig& c) {
  if (c.beams < 1 || c.azimuth_samples < 1) throw std::invalid_argument("synthetic_scan: beams and azimuth samples must be >= 1");
  if (!(c.max_range_m > 0.0)) throw std::invalid_argument("synthetic_scan: max_range_m must be > 0");
  const Eigen::Vector3d o = Eigen::Vector3d::Zero();
  if (!((o.array() > c.room_min.array()).all() && (o.array() < c.room_max.array()).all()))
    throw std::invalid_argument("synthetic_scan: the sensor (origin) must be inside the room");
  std::vector<Eigen::Vector3f> hits, misses;
  hits.reserve(static_cast<std::size_t>(c.beams * c.azimuth_samples));
  const double deg = std::numbers::pi / 180.0;
  for (int a = 0; a < c.azimuth_samples; ++a) {
    const double az = 2.0 * std::numbers::pi * a / c.azimuth_samples;
    for (int b = 0; b < c.beams; ++b) {
      const double el = c.beams == 1 ? c.min_elevation_deg * deg
                                     : (c.min_elevation_deg + (c.max_elevation_deg - c.min_elevation_deg) * b / (c.beams - 1)) * deg;
      const Eigen::Vector3d d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      int axis = -1;
      double t = inside_box_exit(o, d, c.room_min, c.room_max, &axis);
      const bool through_ceiling = c.open_ceiling && axis == 2 && d.z() > 0.0;
      if (through_ceiling) t = kInf;
      t = std::min(t, cylinder_entry(o, d, c.pillar_xy, c.pillar_radius_m));
      t = std::min(t, box_entry(o, d, c.crate_min, c.crate_max));
      if (!(t <= c.max_range_m)) {
        misses.push_back(d.cast<float>());
        continue;
      }
      const std::uint64_t index = static_cast<std::uint64_t>(a) * static_cast<std::uint64_t>(c.beams) + static_cast<std::uint64_t>(b);
      const double r = t + c.range_noise_m * normal(c.seed, index);
      hits.push_back((d * r).cast<float>());
    }
  }
  Frame f;
  f.points.resize(3, static_cast<Eigen::Index>(hits.size()));
  for (std::size_t i = 0; i < hits.size(); ++i) f.points.col(static_cast<Eigen::Index>(i)) = hits[i];
  f.no_return_dirs.resize(3, static_cast<Eigen::Index>(misses.size()));
  for (std::size_t i = 0; i < misses.size(); ++i) f.no_return_dirs.col(static_cast<Eigen::Index>(i)) = misses[i];
  return f;
}

}  // namespace gmmx::mapping
