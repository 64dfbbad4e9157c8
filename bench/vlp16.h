#pragma once
// The beam directions of the synthetic VLP-16-like scans the ray-tracing and sparse-grid benchmarks
// trace (16 beams over +-15 deg).
#include <cmath>

#include <Eigen/Core>

namespace gmmx::bench {

/// Unit direction of beam b (elevation -15 + 2 b deg) at azimuth a of n over 360 deg.
inline Eigen::Vector3f vlp16_direction(int b, int a, int n) {
  const float el = (-15.0f + 2.0f * static_cast<float>(b)) * 3.14159265f / 180.0f;
  const float az = 2.0f * 3.14159265f * static_cast<float>(a) / static_cast<float>(n);
  return {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
}

}  // namespace gmmx::bench
