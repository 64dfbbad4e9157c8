#pragma once
// Core value types shared by every pipeline stage. Frames and units are in the names: T_W_S maps
// sensor-frame points to the world frame; lengths are metres, times seconds.

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace gmmx {

/// 3 x N float32 points, column-major: point n is col(n), stored x, y, z contiguously.
using Points = Eigen::Matrix<float, 3, Eigen::Dynamic>;

/// A rigid transform, double precision (poses accumulate; points are float).
using Pose = Eigen::Isometry3d;

/// One sensor sweep.
struct Frame {
  double t = 0.0;                     ///< seconds since the start of the run
  Pose T_W_S = Pose::Identity();      ///< sensor to world
  Points points;                      ///< returns, sensor frame, in scan (azimuth) order
  Points no_return_dirs;              ///< unit directions of beams with no return, sensor frame
  std::uint64_t sequence = 0;         ///< frame counter of its source
};

/// Axis-aligned box [min, max] in the world frame.
struct Box {
  Eigen::Vector3f min = Eigen::Vector3f::Zero();
  Eigen::Vector3f max = Eigen::Vector3f::Zero();

  bool empty() const { return (max.array() <= min.array()).any(); }
  Eigen::Vector3f size() const { return (max - min).cwiseMax(0.0f); }
  bool contains(const Eigen::Vector3f& p) const {
    return (p.array() >= min.array()).all() && (p.array() <= max.array()).all();
  }
  float volume() const { return empty() ? 0.0f : size().prod(); }
};

}  // namespace gmmx
