#pragma once
// Windowed EM fitting (Section IV-A): seeded k-means++ initialisation and the EM loop of many
// windows at once, one runtime em_step launch per iteration for all windows still running.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "pipeline/mapping/mapping_config.h"
#include "pipeline/types.h"
#include "runtime/runtime.h"

namespace gmmx::mapping {

/// A mixture in double precision, in the frame of the points it was fitted on.
struct WindowGmm {
  std::vector<double> weights;
  std::vector<Eigen::Vector3d> means;
  std::vector<Eigen::Matrix3d> covariances;
  std::size_t size() const { return weights.size(); }
};

struct WindowFit {
  WindowGmm gmm;
  WindowGmm initial;                 ///< the parameters EM started from (same frame as gmm)
  std::size_t points = 0;
  int iterations = 0;                ///< M-steps done (scikit-learn's n_iter_)
  bool converged = false;
  /// Mean per-point log-likelihood of the last E-step, i.e. of the parameters before the last
  /// M-step (scikit-learn's lower_bound_ for a GaussianMixture), nats.
  double mean_log_likelihood = 0.0;
};

/// Windows are the ranges [offsets[w], offsets[w+1]) of points.
struct WindowedPoints {
  Points points;
  std::vector<std::size_t> offsets;  ///< size windows() + 1, non-decreasing, back() == points.cols()
  std::size_t windows() const { return offsets.empty() ? 0 : offsets.size() - 1; }
};

/// Components a window of n points gets: min(components, n) (a window cannot support more
/// components than points; an empty window gets none).
int components_for(std::size_t n, int components);

/// k-means++ seeding (Arthur & Vassilvitskii 2007) with uniform draws from Philox4x32-10, key =
/// seed, counter = (stream, draw), then up to kmeans_iter Lloyd iterations; weights, means and
/// covariances from the hard assignment as scikit-learn's _initialize (nk + 10 eps, reg_covar on
/// the diagonal); an empty cluster keeps its seed as mean and gets the window's covariance.
/// points.cols() >= 1; components in [1, points.cols()].
WindowGmm initialise_kmeanspp(const Points& points, int components, const EmConfig& config, std::uint64_t stream);

/// Symmetrises c and raises its eigenvalues to at least floor (the clamp used when rounding made a
/// covariance indefinite). Returns true if it had to change the eigenvalues.
bool make_spd(Eigen::Matrix3d& c, double floor);

/// The kernel constants of one mixture (kernels/em_step.h layout, GMMX_EM_CONST_STRIDE floats per
/// component, written to out): float mean, U = L^-T from the double Cholesky Sigma = L L^T, and
/// log(pi) + log det U - 1.5 log(2 pi). Covariances that fail the Cholesky are first clamped by
/// make_spd(floor) in place.
void em_constants(WindowGmm& g, double floor, float* out);

/// Fits every window. init, if given, holds one WindowGmm per window (same frame as points) and
/// replaces the k-means++ initialisation. Windows with no points give an empty WindowGmm.
/// If fixed_iterations, every window runs exactly max_iter iterations (no tolerance test).
std::vector<WindowFit> fit_windows(rt::Runtime& runtime, const WindowedPoints& windows, int components,
                                   const EmConfig& config, const std::vector<WindowGmm>* init = nullptr,
                                   bool fixed_iterations = false);

}  // namespace gmmx::mapping
