#include "reference/em_reference.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

#include <Eigen/Cholesky>
#include <Eigen/LU>

namespace gmmx::reference {
namespace {

double log_gauss(const Eigen::Vector3d& x, const Eigen::Vector3d& mu, const Eigen::Matrix3d& cov) {
  Eigen::LLT<Eigen::Matrix3d> llt(cov);
  if (llt.info() != Eigen::Success) throw std::runtime_error("reference EM: covariance not SPD");
  const Eigen::Matrix3d L = llt.matrixL();
  const Eigen::Vector3d y = L.triangularView<Eigen::Lower>().solve(x - mu);
  const double log_det = 2.0 * (std::log(L(0, 0)) + std::log(L(1, 1)) + std::log(L(2, 2)));
  return -0.5 * y.squaredNorm() - 0.5 * log_det - 1.5 * std::log(2.0 * std::numbers::pi);
}

}  // namespace

EStep e_step(const std::vector<Eigen::Vector3d>& x, const WindowGmm& g) {
  const std::size_t N = x.size(), M = g.size();
  EStep e;
  e.resp.assign(N * M, 0.0);
  e.nk.assign(M, 0.0);
  e.sum_x.assign(M, Eigen::Vector3d::Zero());
  e.sum_xx.assign(M, Eigen::Matrix3d::Zero());
  std::vector<double> lp(M);
  for (std::size_t n = 0; n < N; ++n) {
    double mx = -std::numeric_limits<double>::infinity();
    for (std::size_t m = 0; m < M; ++m) {
      lp[m] = std::log(g.weights[m]) + log_gauss(x[n], g.means[m], g.covariances[m]);
      mx = std::max(mx, lp[m]);
    }
    double s = 0.0;
    for (std::size_t m = 0; m < M; ++m) s += std::exp(lp[m] - mx);
    const double lse = mx + std::log(s);
    e.log_likelihood += lse;
    for (std::size_t m = 0; m < M; ++m) {
      const double r = std::exp(lp[m] - lse);  // Eq. (1)
      e.resp[n * M + m] = r;
      e.nk[m] += r;
      e.sum_x[m] += r * x[n];
      e.sum_xx[m] += r * x[n] * x[n].transpose();
    }
  }
  return e;
}

WindowGmm m_step(const std::vector<Eigen::Vector3d>& x, const EStep& e, double reg_covar) {
  const std::size_t N = x.size(), M = e.nk.size();
  WindowGmm g;
  g.weights.reserve(M);
  g.means.reserve(M);
  g.covariances.reserve(M);
  double total = 0.0;
  for (std::size_t m = 0; m < M; ++m) {
    const double nk = e.nk[m] + 10.0 * std::numeric_limits<double>::epsilon();
    Eigen::Vector3d mu = Eigen::Vector3d::Zero();
    for (std::size_t n = 0; n < N; ++n) mu += e.resp[n * M + m] * x[n];
    mu /= nk;  // Eq. (2)
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (std::size_t n = 0; n < N; ++n) cov += e.resp[n * M + m] * (x[n] - mu) * (x[n] - mu).transpose();
    cov /= nk;  // Eq. (3)
    cov.diagonal().array() += reg_covar;
    g.means.push_back(mu);
    g.covariances.push_back(cov);
    g.weights.push_back(nk);  // Eq. (4), renormalised below as scikit-learn
    total += nk;
  }
  for (auto& w : g.weights) w /= total;
  return g;
}

double log_likelihood(const std::vector<Eigen::Vector3d>& x, const WindowGmm& g) { return e_step(x, g).log_likelihood; }

EmResult fit(const std::vector<Eigen::Vector3d>& x, const WindowGmm& init, int max_iter, double tol, double reg_covar,
             bool fixed_iterations) {
  EmResult r;
  r.gmm = init;
  double prev = -std::numeric_limits<double>::infinity();
  for (int it = 1; it <= max_iter; ++it) {
    const EStep e = e_step(x, r.gmm);
    r.gmm = m_step(x, e, reg_covar);
    r.iterations = it;
    r.mean_log_likelihood = e.log_likelihood / static_cast<double>(x.size());
    const double change = r.mean_log_likelihood - prev;
    prev = r.mean_log_likelihood;
    if (!fixed_iterations && std::abs(change) < tol) {
      r.converged = true;
      break;
    }
  }
  return r;
}

std::vector<Eigen::Vector3d> to_vectors(const Points& p) {
  std::vector<Eigen::Vector3d> v(static_cast<std::size_t>(p.cols()));
  for (Eigen::Index i = 0; i < p.cols(); ++i) v[static_cast<std::size_t>(i)] = p.col(i).cast<double>();
  return v;
}

}  // namespace gmmx::reference
