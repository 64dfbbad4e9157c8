#pragma once
// A 3D Gaussian mixture: the map primitive that gmmx stores and transmits.
//
// Component layout is the wire layout of Section VI: 10 float32 per component, the upper triangle
// of the covariance (xx, xy, xz, yy, yz, zz), the mean (x, y, z) and the weight. A Gmm also carries
// its support size N (the number of points it was fitted on), which the merge of Eqs. (5)-(6) needs.

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "pipeline/types.h"

namespace gmmx {

struct GaussianComponent {
  float cov[6];   ///< xx, xy, xz, yy, yz, zz (m^2)
  float mean[3];  ///< m
  float weight;   ///< mixing weight pi_m in [0, 1]

  Eigen::Vector3f mean_vec() const { return {mean[0], mean[1], mean[2]}; }
  Eigen::Matrix3f cov_mat() const {
    Eigen::Matrix3f c;
    c << cov[0], cov[1], cov[2], cov[1], cov[3], cov[4], cov[2], cov[4], cov[5];
    return c;
  }
  void set_mean(const Eigen::Vector3f& m) {
    mean[0] = m.x();
    mean[1] = m.y();
    mean[2] = m.z();
  }
  void set_cov(const Eigen::Matrix3f& c) {
    cov[0] = c(0, 0);
    cov[1] = 0.5f * (c(0, 1) + c(1, 0));
    cov[2] = 0.5f * (c(0, 2) + c(2, 0));
    cov[3] = c(1, 1);
    cov[4] = 0.5f * (c(1, 2) + c(2, 1));
    cov[5] = c(2, 2);
  }
};
static_assert(sizeof(GaussianComponent) == 10 * sizeof(float), "wire layout: 10 float32 per component");

/// Largest |sum of weights - 1| of a stored mixture (float32 weights of up to thousands of
/// components), the same for every reader (JSON, link, validate_gmm).
inline constexpr double kWeightSumTolerance = 1e-4;

/// A mixture in the world (or sensor) frame with the support size it was fitted on.
struct Gmm {
  std::vector<GaussianComponent> components;
  std::uint64_t support = 0;  ///< N, number of points the mixture was fitted on (Eq. 5)

  std::size_t size() const { return components.size(); }
  bool empty() const { return components.empty(); }
};

}  // namespace gmmx
