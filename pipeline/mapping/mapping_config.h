#pragma once
// Configuration of the scan-to-GMM mapping stage (Section IV-A). Plain structs; every default is
// the paper's value or, where the paper is silent, scikit-learn's definition, with the reason.

#include <cstddef>
#include <cstdint>
#include <string>

namespace gmmx::mapping {

/// Expectation maximisation of one window (the meaning of each field is scikit-learn's
/// sklearn.mixture.GaussianMixture, so results can be checked against it).
struct EmConfig {
  /// Upper bound on EM iterations (E+M pairs) per window. 100: scikit-learn's default; converged
  /// windows of a LiDAR scan stop after 5-30.
  int max_iter = 100;
  /// Convergence: |change of the mean per-point log-likelihood| < tol between iterations (nats).
  /// 1e-3: scikit-learn's default; the paper does not state its tolerance.
  double tol = 1e-3;
  /// Added to the diagonal of every covariance in the M-step (m^2), as scikit-learn's reg_covar.
  /// 1e-6: scikit-learn's default; keeps covariances of planar/collinear windows SPD.
  double reg_covar = 1e-6;
  /// Seed of the Random123 Philox stream of the k-means++ initialisation (counter = window, draw).
  /// 0: any fixed value gives reproducible maps; the same seed gives the same fit on every backend.
  std::uint64_t seed = 0;
  /// Lloyd iterations after k-means++ seeding, before EM (stops early when assignments settle).
  /// 5: enough to move seeds off outliers; sklearn runs k-means to convergence, which costs more
  /// than the EM of a 10-component window.
  int kmeans_iter = 5;
  /// Points EM fits per component of a window (0: all). A window of more than this times its
  /// components is fitted on an evenly spread subset of that many of its points (its support, the
  /// weight of Eqs. (5)-(6), stays its full count): the mixture is a maximum-likelihood fit of the
  /// window's distribution from hundreds of points per component. 288: a window of the paper's
  /// VLP-16 (28,800 beams) holds at most 2880 points for 10 components (10 windows) and 28,800 for
  /// 100 (windowless), so its scans are fitted on every point either way.
  std::size_t max_points_per_component = 288;

  /// Throws std::invalid_argument "path.field: must be RANGE, got VALUE" (pipeline/field_check.h).
  void validate(const std::string& path = "EmConfig") const;
};

/// The mapping range r_max that splits a scan comes from the system's SensorModel
/// (pipeline/sensor_model.h), which every function of this stage takes beside this config.
struct MappingConfig {
  /// Windows of consecutive azimuth-ordered points per GMM (W). 10: the paper's value.
  int windows = 10;
  /// Components per window (M). 10: the paper's value, so a keyframe holds 2 * W * M = 200.
  int components = 10;
  /// Returns closer than this (m) carry no direction and are dropped (counted). 1 mm: far below
  /// any LiDAR's minimum range, far above float rounding of a zero vector.
  double min_range_m = 1e-3;
  EmConfig em;

  /// The fields alone; min_range_m < r_max_m is checked with the sensor model (validate_with_r_max).
  void validate(const std::string& path = "MappingConfig") const;
};

/// config.validate(mapping_path), then min_range_m < the sensor model's r_max_m, which the mapping
/// stage needs (the sensor model itself is validated by its owner).
void validate_with_r_max(const MappingConfig& config, double r_max_m, const std::string& mapping_path);

}  // namespace gmmx::mapping
