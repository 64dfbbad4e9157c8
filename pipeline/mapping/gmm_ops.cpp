#include "pipeline/mapping/gmm_ops.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <vector>

#include <Eigen/Cholesky>

namespace gmmx::mapping {

double log_density(const Gmm& gmm, const Eigen::Vector3d& x) {
  if (gmm.empty()) return -std::numeric_limits<double>::infinity();
  std::vector<double> lp(gmm.size());
  double mx = -std::numeric_limits<double>::infinity();
  for (std::size_t m = 0; m < gmm.size(); ++m) {
    const auto& c = gmm.components[m];
    const Eigen::Matrix3d cov = c.cov_mat().cast<double>();
    Eigen::LLT<Eigen::Matrix3d> llt(cov);
    if (llt.info() != Eigen::Success) throw std::invalid_argument("log_density: covariance of component " + std::to_string(m) + " is not SPD");
    const Eigen::Matrix3d L = llt.matrixL();
    const Eigen::Vector3d y = L.triangularView<Eigen::Lower>().solve(x - c.mean_vec().cast<double>());
    const double log_det = 2.0 * (std::log(L(0, 0)) + std::log(L(1, 1)) + std::log(L(2, 2)));
    lp[m] = std::log(static_cast<double>(c.weight)) - 0.5 * (y.squaredNorm() + log_det) -
            1.5 * std::log(2.0 * std::numbers::pi);
    mx = std::max(mx, lp[m]);
  }
  if (!std::isfinite(mx)) return mx;
  double s = 0.0;
  for (double v : lp) s += std::exp(v - mx);
  return mx + std::log(s);
}

Gmm transform(const Gmm& gmm, const Pose& T) {
  Gmm out = gmm;
  const Eigen::Matrix3d R = T.linear();
  for (auto& c : out.components) {
    const Eigen::Vector3d m = T * c.mean_vec().cast<double>();
    const Eigen::Matrix3d cov = R * c.cov_mat().cast<double>() * R.transpose();
    c.set_mean(m.cast<float>());
    c.set_cov(cov.cast<float>());
  }
  return out;
}

bool covariance_is_spd(const GaussianComponent& c) {
  for (float v : c.cov)
    if (!std::isfinite(v)) return false;
  Eigen::LLT<Eigen::Matrix3d> llt(c.cov_mat().cast<double>());
  if (llt.info() != Eigen::Success) return false;
  const Eigen::Matrix3d L = llt.matrixL();
  return L(0, 0) > 0.0 && L(1, 1) > 0.0 && L(2, 2) > 0.0;
}

void validate_gmm(const Gmm& gmm, const std::string& what) {
  double sum = 0.0;
  for (std::size_t m = 0; m < gmm.size(); ++m) {
    const auto& c = gmm.components[m];
    const std::string where = what + ": component " + std::to_string(m) + ": ";
    for (float v : c.mean)
      if (!std::isfinite(v)) throw std::invalid_argument(where + "non-finite mean");
    if (!std::isfinite(c.weight) || c.weight < 0.0f || c.weight > 1.0f)
      throw std::invalid_argument(where + "weight " + std::to_string(c.weight) + " outside [0, 1]");
    if (!covariance_is_spd(c)) throw std::invalid_argument(where + "covariance is not symmetric positive definite");
    sum += static_cast<double>(c.weight);
  }
  if (!gmm.empty() && std::abs(sum - 1.0) > kWeightSumTolerance)
    throw std::invalid_argument(what + ": weights sum to " + std::to_string(sum) + ", not 1");
}

Gmm to_gmm(const WindowGmm& window, std::uint64_t support) {
  Gmm g;
  g.support = support;
  g.components.reserve(window.size());
  for (std::size_t m = 0; m < window.size(); ++m) {
    GaussianComponent c{};
    c.set_mean(window.means[m].cast<float>());
    c.set_cov(window.covariances[m].cast<float>());
    c.weight = static_cast<float>(window.weights[m]);
    g.components.push_back(c);
  }
  return g;
}

Gmm merge(std::span<const Gmm> parts) {
  Gmm out;
  std::uint64_t total = 0;
  for (const auto& p : parts) total += p.support;  // Eq. (5)
  out.support = total;
  if (total == 0) return out;
  for (const auto& p : parts) {
    if (p.support == 0) continue;
    for (auto c : p.components) {
      // Eq. (6): pi* = N_i pi / N*.
      c.weight = static_cast<float>(static_cast<double>(p.support) * static_cast<double>(c.weight) /
                                    static_cast<double>(total));
      out.components.push_back(c);
    }
  }
  return out;
}

Gmm merge(const Gmm& a, const Gmm& b) {
  const Gmm parts[2] = {a, b};
  return merge(std::span<const Gmm>(parts, 2));
}

}  // namespace gmmx::mapping
