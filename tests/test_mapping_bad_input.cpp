// Bad and degenerate input to the mapping stage: empty scans, fewer points than components,
// identical, collinear and coplanar points, NaN/Inf, coordinates of 1e6 m, invalid configs. No
// crash; every covariance SPD; or a clear std::invalid_argument where no fit is possible.
#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "pipeline/mapping/em_fit.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/gmm_ops.h"
#include "reference/em_reference.h"
#include "runtime/em_step.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

// The two fits of the same data differ only by float rounding of window-local coordinates
// (~1e-7 m), amplified by 30 EM iterations.
constexpr double kFarMeanAbsTol_m = 1e-4;
constexpr double kFarCovAbsTol_m2 = 1e-4;

class BadInput : public ::testing::TestWithParam<test::BackendCase> {
 protected:
  mapping::FitResult fit(const Points& pts, int windows, int components, double r_max = 5.0, double reg = 1e-6) {
    rt::Runtime runtime(GetParam().options);
    Frame f;
    f.points = pts;
    mapping::MappingConfig cfg;
    cfg.windows = windows;
    cfg.components = components;
    cfg.em.reg_covar = reg;
    SensorModel sensor;
    sensor.r_max_m = r_max;
    return mapping::fit_scan(runtime, f, sensor, cfg);
  }
};

void expect_valid(const mapping::FitResult& r) {
  EXPECT_NO_THROW(mapping::validate_gmm(r.occupied, "occupied"));
  EXPECT_NO_THROW(mapping::validate_gmm(r.free, "free"));
  for (const auto& c : r.occupied.components) EXPECT_TRUE(mapping::covariance_is_spd(c));
  for (const auto& c : r.free.components) EXPECT_TRUE(mapping::covariance_is_spd(c));
}

Points cluster(int n, const Eigen::Vector3d& centre, const Eigen::Vector3d& sigma, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  Points p(3, n);
  for (int i = 0; i < n; ++i)
    p.col(i) = (centre + sigma.cwiseProduct(Eigen::Vector3d(g(rng), g(rng), g(rng)))).cast<float>();
  return p;
}

TEST_P(BadInput, EmptyScanGivesEmptyMixtures) {
  const auto r = fit(Points(3, 0), 10, 10);
  EXPECT_TRUE(r.occupied.empty());
  EXPECT_TRUE(r.free.empty());
  EXPECT_EQ(r.occupied.support, 0u);
  EXPECT_EQ(r.free.support, 0u);
}

TEST_P(BadInput, AllNonFiniteIsDroppedAndCounted) {
  Points p(3, 4);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  p << nan, 1, inf, 0, 1, nan, 1, -inf, 1, 1, 1, 0;
  const auto r = fit(p, 10, 10);
  EXPECT_EQ(r.dropped_non_finite, 4u);
  EXPECT_TRUE(r.occupied.empty());
}

TEST_P(BadInput, NonFiniteMixedWithValidPointsIsDropped) {
  Points p = cluster(500, {1, 1, 0}, {0.2, 0.2, 0.1}, 3);
  p(0, 10) = std::numeric_limits<float>::quiet_NaN();
  p(2, 20) = std::numeric_limits<float>::infinity();
  const auto r = fit(p, 2, 5);
  EXPECT_EQ(r.dropped_non_finite, 2u);
  EXPECT_EQ(r.occupied.support, 498u);
  expect_valid(r);
}

TEST_P(BadInput, FewerPointsThanComponents) {
  const Points p = cluster(7, {1, 2, 0}, {0.3, 0.3, 0.3}, 4);
  const auto one = fit(p, 1, 10);
  EXPECT_EQ(one.occupied.size(), 7u);  // min(M, n) components
  expect_valid(one);
  const auto many = fit(p, 10, 10);  // 10 windows, 7 points: 7 windows of one point
  EXPECT_EQ(many.occupied.size(), 7u);
  EXPECT_EQ(many.occupied.support, 7u);
  expect_valid(many);
}

TEST_P(BadInput, AllPointsIdentical) {
  Points p(3, 1000);
  p.colwise() = Eigen::Vector3f(1.0f, 2.0f, 0.5f);
  const auto r = fit(p, 2, 10);
  expect_valid(r);
  for (const auto& c : r.occupied.components) EXPECT_TRUE(c.mean_vec().isApprox(Eigen::Vector3f(1.0f, 2.0f, 0.5f), 1e-5f));
  // reg_covar 0: no variance at all; covariances are floored (documented) and stay SPD.
  expect_valid(fit(p, 1, 3, 5.0, 0.0));
}

TEST_P(BadInput, CollinearAndCoplanarWindows) {
  Points line(3, 800), plane(3, 800);
  for (int i = 0; i < 800; ++i) {
    line.col(i) = Eigen::Vector3f(0.5f + 0.003f * static_cast<float>(i), 0.2f, -0.3f);
    plane.col(i) = Eigen::Vector3f(0.5f + 0.1f * static_cast<float>(i % 20), -1.0f + 0.1f * static_cast<float>(i / 20), 0.25f);
  }
  expect_valid(fit(line, 3, 10));
  expect_valid(fit(plane, 3, 10));
  expect_valid(fit(plane, 3, 10, 5.0, 0.0));
}

TEST_P(BadInput, CoordinatesOfAMillionMetres) {
  // A cluster 1e6 m away (float spacing there: 6 cm, so metre-sized structure) and the same data
  // near the origin (shifted in double): the window-centre shift makes the fits agree and the
  // covariances SPD. (Without it, E[x x^T] - mu mu^T at 1e6 m would cancel to noise in float.)
  const Points near = cluster(3000, {1.0, -2.0, 0.5}, {3.0, 2.0, 1.0}, 5);
  const Eigen::Vector3f offset(1e6f, -1e6f, 1e6f);
  Points far = near.colwise() + offset;
  Points far_back(3, far.cols());
  for (Eigen::Index i = 0; i < far.cols(); ++i)
    far_back.col(i) = (far.col(i).cast<double>() - offset.cast<double>()).cast<float>();  // exact data at 1e6
  rt::Runtime runtime(GetParam().options);
  mapping::EmConfig cfg;
  cfg.max_iter = 30;
  const auto f_far = mapping::fit_windows(runtime, {far, {0, 3000}}, 4, cfg, nullptr, /*fixed_iterations=*/true);
  // The same start for the data near the origin, and the same number of iterations.
  std::vector<mapping::WindowGmm> init = {f_far[0].initial};
  for (auto& m : init[0].means) m -= offset.cast<double>();
  const auto f_near = mapping::fit_windows(runtime, {far_back, {0, 3000}}, 4, cfg, &init, true);
  ASSERT_EQ(f_far[0].gmm.size(), 4u);
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_LT((f_far[0].gmm.means[k] - offset.cast<double>() - f_near[0].gmm.means[k]).cwiseAbs().maxCoeff(), kFarMeanAbsTol_m);
    EXPECT_LT((f_far[0].gmm.covariances[k] - f_near[0].gmm.covariances[k]).cwiseAbs().maxCoeff(), kFarCovAbsTol_m2);
    EXPECT_GT(f_far[0].gmm.covariances[k].llt().matrixL().toDenseMatrix().diagonal().minCoeff(), 0.0);
  }
  // Through fit_scan too (a huge mapping range keeps them occupied).
  expect_valid(fit(far, 2, 10, 1e7));
}

INSTANTIATE_TEST_SUITE_P(Backends, BadInput, ::testing::ValuesIn(test::backend_cases()), test::backend_case_name);

TEST(BadConfig, IsRejectedWithAClearError) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  rt::Runtime runtime(o);
  Frame f;
  f.points = cluster(100, {1, 0, 0}, {0.1, 0.1, 0.1}, 6);
  auto expect_bad = [&](auto edit) {
    mapping::MappingConfig c;
    edit(c);
    EXPECT_THROW(mapping::fit_scan(runtime, f, SensorModel{}, c), std::invalid_argument);
  };
  expect_bad([](mapping::MappingConfig& c) { c.windows = 0; });
  expect_bad([](mapping::MappingConfig& c) { c.components = 0; });
  for (const double r_max : {-1.0, 0.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    SensorModel sensor;
    sensor.r_max_m = r_max;
    EXPECT_THROW(mapping::fit_scan(runtime, f, sensor, mapping::MappingConfig{}), std::invalid_argument) << r_max;
  }
  expect_bad([](mapping::MappingConfig& c) { c.em.max_iter = 0; });
  expect_bad([](mapping::MappingConfig& c) { c.em.tol = -1.0; });
  expect_bad([](mapping::MappingConfig& c) { c.em.reg_covar = std::numeric_limits<double>::infinity(); });
}

TEST(BadConfig, InitialisationAndWindowsValidateTheirArguments) {
  const Points p = cluster(5, {0, 0, 0}, {1, 1, 1}, 7);
  mapping::EmConfig cfg;
  EXPECT_THROW(mapping::initialise_kmeanspp(Points(3, 0), 1, cfg, 0), std::invalid_argument);
  EXPECT_THROW(mapping::initialise_kmeanspp(p, 6, cfg, 0), std::invalid_argument);
  EXPECT_THROW(mapping::azimuth_windows(p, 0), std::invalid_argument);
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  rt::Runtime runtime(o);
  EXPECT_THROW(mapping::fit_windows(runtime, {p, {0, 3}}, 2, cfg), std::invalid_argument);  // offsets end early
  Points bad = p;
  bad(1, 2) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(mapping::fit_windows(runtime, {bad, {0, 5}}, 2, cfg), std::invalid_argument);
}

TEST(Validation, RejectsNonSpdAndBadWeights) {
  Gmm g;
  g.support = 10;
  GaussianComponent c{};
  c.cov[0] = 1.0f;
  c.cov[3] = 1.0f;
  c.cov[5] = 1.0f;
  c.weight = 1.0f;
  g.components.push_back(c);
  EXPECT_NO_THROW(mapping::validate_gmm(g));
  g.components[0].cov[1] = 2.0f;  // indefinite
  EXPECT_THROW(mapping::validate_gmm(g), std::invalid_argument);
  g.components[0].cov[1] = 0.0f;
  g.components[0].weight = 0.5f;
  EXPECT_THROW(mapping::validate_gmm(g), std::invalid_argument);
  g.components[0].weight = 1.0f;
  g.components[0].mean[1] = std::numeric_limits<float>::infinity();
  EXPECT_THROW(mapping::validate_gmm(g), std::invalid_argument);
}

}  // namespace
}  // namespace gmmx
