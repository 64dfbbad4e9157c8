#include "reference/gmm_sample_reference.h"

#include <cmath>
#include <numbers>

#include <Eigen/Cholesky>
#include <Random123/philox.h>

namespace gmmx::reference {

Eigen::Matrix3Xd sample_component(const GaussianComponent& c, std::uint64_t seed, std::uint64_t key, std::uint32_t count) {
  Eigen::Matrix3d sigma;
  sigma << c.cov[0], c.cov[1], c.cov[2], c.cov[1], c.cov[3], c.cov[4], c.cov[2], c.cov[4], c.cov[5];
  const Eigen::Matrix3d L = sigma.llt().matrixL();
  const Eigen::Vector3d mu(c.mean[0], c.mean[1], c.mean[2]);
  r123::Philox4x32 philox;
  const r123::Philox4x32::key_type k = {{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32)}};
  Eigen::Matrix3Xd out(3, count);
  for (std::uint32_t j = 0; j < count; ++j) {
    const r123::Philox4x32::ctr_type ctr = {{j, static_cast<std::uint32_t>(key), static_cast<std::uint32_t>(key >> 32), 0u}};
    const auto r = philox(ctr, k);
    double u[4];
    for (int i = 0; i < 4; ++i) u[i] = (static_cast<double>(r[i] >> 8) + 0.5) / 16777216.0;  // (0, 1), 24 bits
    const double r01 = std::sqrt(-2.0 * std::log(u[0]));
    const double r23 = std::sqrt(-2.0 * std::log(u[2]));
    const Eigen::Vector3d z(r01 * std::cos(2.0 * std::numbers::pi * u[1]), r01 * std::sin(2.0 * std::numbers::pi * u[1]),
                            r23 * std::cos(2.0 * std::numbers::pi * u[3]));
    // Plain loops: Eigen's fixed-size product trips a GCC 12 AVX-512 maybe-uninitialized false
    // positive in the sanitizer build.
    for (int row = 0; row < 3; ++row) {
      double x = mu(row);
      for (int col = 0; col <= row; ++col) x += L(row, col) * z(col);
      out(row, j) = x;
    }
  }
  return out;
}

}  // namespace gmmx::reference
