#pragma once
// A plain double-precision EM for full-covariance 3D GMMs, written straight from Eqs. (1)-(4) of
// the paper and scikit-learn's GaussianMixture (nk + 10 eps, reg_covar on the diagonal, weights
// renormalised, convergence on |change of the mean log-likelihood| < tol). Slow and obvious: the
// fast kernels and the fitting pipeline are checked against it.
#include <vector>

#include <Eigen/Core>

#include "pipeline/mapping/em_fit.h"

namespace gmmx::reference {

using mapping::WindowGmm;

/// Responsibilities (Eq. (1), log-sum-exp in double) and their sums.
struct EStep {
  std::vector<double> resp;               ///< resp[n * M + m]
  std::vector<double> nk;                 ///< sum_n r_nm
  std::vector<Eigen::Vector3d> sum_x;     ///< sum_n r_nm x_n
  std::vector<Eigen::Matrix3d> sum_xx;    ///< sum_n r_nm x_n x_n^T
  double log_likelihood = 0.0;            ///< sum_n log p(x_n)
};

EStep e_step(const std::vector<Eigen::Vector3d>& x, const WindowGmm& g);

/// Eqs. (2)-(4) from the responsibilities, as scikit-learn's _m_step.
WindowGmm m_step(const std::vector<Eigen::Vector3d>& x, const EStep& e, double reg_covar);

/// sum_n log sum_m pi_m N(x_n | mu_m, Sigma_m).
double log_likelihood(const std::vector<Eigen::Vector3d>& x, const WindowGmm& g);

struct EmResult {
  WindowGmm gmm;
  int iterations = 0;
  bool converged = false;
  double mean_log_likelihood = 0.0;  ///< of the last E-step (scikit-learn's lower_bound_)
};

/// scikit-learn's fit loop from the given initial parameters.
EmResult fit(const std::vector<Eigen::Vector3d>& x, const WindowGmm& init, int max_iter, double tol,
             double reg_covar, bool fixed_iterations = false);

/// Points of a 3 x N float matrix as double vectors.
std::vector<Eigen::Vector3d> to_vectors(const Points& p);

}  // namespace gmmx::reference
