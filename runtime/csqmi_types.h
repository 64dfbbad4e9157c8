#pragma once
// Contract types of the CSQMI kernel (runtime/csqmi.h), shared with its CPU body.
#include <cstdint>
#include <span>

#include <Eigen/Core>

namespace gmmx::rt {

/// The occupancy grid the beams traverse: cell (x, y, z) covers [origin + i res, origin + (i+1) res)
/// per axis, linear index x + nx (y + ny z); p = 1 / (1 + exp(-log_odds)) where observed != 0, else
/// the prior 0.5.
struct CsqmiGrid {
  std::span<const float> log_odds;
  std::span<const std::uint8_t> observed;
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();
  Eigen::Vector3f origin_m = Eigen::Vector3f::Zero();
  float resolution_m = 0.2f;
};

}  // namespace gmmx::rt
