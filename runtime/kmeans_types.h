#pragma once
// Contract type of the k-means initialisation (runtime/kmeans.h), shared with its CPU body.
#include <vector>

#include <Eigen/Core>

namespace gmmx::rt {

/// The moments of a hard k-means assignment of one window, per cluster k.
struct KMeansMoments {
  std::vector<double> nk;                ///< nk_epsilon + the cluster's point count (added one by one)
  std::vector<Eigen::Vector3d> means;    ///< sum / nk, or the cluster's centre when nk < 1
  std::vector<Eigen::Matrix3d> scatter;  ///< sum over its points of (x - mean)(x - mean)^T
  bool any_empty = false;                ///< some cluster has no point
  Eigen::Matrix3d window_covariance = Eigen::Matrix3d::Zero();  ///< of all points (/ n), if any_empty
};

}  // namespace gmmx::rt
