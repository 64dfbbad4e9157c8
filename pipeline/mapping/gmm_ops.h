#pragma once
// Gmm utilities: log-density, rigid transforms, SPD validation, conversion from a fitted window
// and the merge of Eqs. (5)-(6).

#include <span>
#include <string>

#include "pipeline/gmm.h"
#include "pipeline/mapping/em_fit.h"
#include "pipeline/types.h"

namespace gmmx::mapping {

/// log sum_m pi_m N(x | mu_m, Sigma_m) in double (max-shifted log-sum-exp); -inf for an empty
/// mixture. Throws std::invalid_argument if a covariance is not SPD.
double log_density(const Gmm& gmm, const Eigen::Vector3d& x);

/// Mixture in another frame: mu' = R mu + t, Sigma' = R Sigma R^T (computed in double).
Gmm transform(const Gmm& gmm, const Pose& T);

/// True if the covariance is symmetric (as stored) and its Cholesky factorisation succeeds in
/// double with a positive pivot.
bool covariance_is_spd(const GaussianComponent& c);

/// Throws std::invalid_argument naming `what` and the first offending component: non-finite
/// values, a weight outside [0, 1], weights not summing to 1 within 1e-4, or a covariance that is
/// not SPD. An empty mixture is valid.
void validate_gmm(const Gmm& gmm, const std::string& what = "gmm");

/// A fitted window as a Gmm with support n (float storage).
Gmm to_gmm(const WindowGmm& window, std::uint64_t support);

/// Eqs. (5)-(6) for any number of mixtures: N* = sum_i N_i, and each weight of mixture i becomes
/// N_i pi / N* (evaluated in double, then stored as float). Mixtures with support 0 contribute no
/// components. For two mixtures this is exactly Eq. (6).
Gmm merge(std::span<const Gmm> parts);
Gmm merge(const Gmm& a, const Gmm& b);

}  // namespace gmmx::mapping
