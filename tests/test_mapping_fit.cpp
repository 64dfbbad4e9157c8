// GMM fitting of a scan: the EM loop against scikit-learn (outside oracle, same initialisation),
// the full windowed fit of the synthetic scan against the double reference EM, the merge of
// Eqs. (5)-(6), and the held-out likelihood on real Velodyne scans against scikit-learn's fit.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <tuple>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>
#include <nlohmann/json.hpp>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/mapping/em_fit.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/gmm_ops.h"
#include "pipeline/mapping/scan_split.h"
#include "pipeline/mapping/synthetic_scan.h"
#include "reference/em_reference.h"
#include "runtime/kmeans.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

using mapping::WindowGmm;
using nlohmann::json;

// gmmx (float32 responsibilities) vs scikit-learn (float64) from the same start, to convergence:
// EM amplifies rounding a little each iteration; on well-separated clusters these hold.
constexpr double kSkWeightAbsTol = 2e-4;
constexpr double kSkMeanAbsTol_m = 2e-4;
constexpr double kSkCovRelTol = 2e-3;
constexpr double kSkLowerBoundAbsTol = 1e-4;  // nats per point
// Same for the double reference EM on the synthetic scan's windows.
constexpr double kRefMeanAbsTol_m = 1e-3;
constexpr double kRefCovRelTol = 1e-2;
constexpr double kRefWeightAbsTol = 1e-3;
// Held-out mean log-likelihood on a real scan: gmmx (k-means++ + 5 Lloyd iterations) and
// scikit-learn (full k-means init) reach different local optima; gmmx must not be worse by more
// than this many nats per point.
constexpr double kHeldOutMarginNats = 0.1;

/// Runs tests/scripts/sklearn_gmm.py; nullopt (with reason) if python or sklearn is missing.
std::optional<json> run_sklearn(const json& spec, std::string* reason) {
  const std::string python = GMMX_PYTHON;
  if (!std::filesystem::exists(python)) {
    *reason = python + " not found";
    return std::nullopt;
  }
  const std::string dir = test::temp_dir("sklearn");
  const std::string in = dir + "/in.json", out = dir + "/out.json";
  std::ofstream(in) << spec.dump();
  std::string output;
  const int rc = test::run_command(python + " " + test::source_dir() + "/tests/scripts/sklearn_gmm.py " + in + " " +
                                       out + " 2>&1",
                                   &output);
  if (rc == 3 || output.find("No module named") != std::string::npos) {
    *reason = "scikit-learn unavailable: " + output;
    return std::nullopt;
  }
  if (rc != 0) throw std::runtime_error("sklearn_gmm.py failed (" + std::to_string(rc) + "): " + output);
  std::ifstream f(out);
  return json::parse(f);
}

json points_json(const Points& p, Eigen::Index begin, Eigen::Index end) {
  json a = json::array();
  for (Eigen::Index i = begin; i < end; ++i) a.push_back({p(0, i), p(1, i), p(2, i)});
  return a;
}

json gmm_init_json(const WindowGmm& g) {
  json w = json::array(), m = json::array(), prec = json::array();
  for (std::size_t k = 0; k < g.size(); ++k) {
    w.push_back(g.weights[k]);
    m.push_back({g.means[k].x(), g.means[k].y(), g.means[k].z()});
    const Eigen::Matrix3d P = g.covariances[k].inverse();
    prec.push_back({{P(0, 0), P(0, 1), P(0, 2)}, {P(1, 0), P(1, 1), P(1, 2)}, {P(2, 0), P(2, 1), P(2, 2)}});
  }
  return {{"weights", w}, {"means", m}, {"precisions", prec}};
}

WindowGmm gmm_from_json(const json& j) {
  WindowGmm g;
  for (std::size_t k = 0; k < j["weights"].size(); ++k) {
    g.weights.push_back(j["weights"][k].get<double>());
    const auto& m = j["means"][k];
    g.means.emplace_back(m[0].get<double>(), m[1].get<double>(), m[2].get<double>());
    Eigen::Matrix3d c;
    for (int r = 0; r < 3; ++r)
      for (int s = 0; s < 3; ++s) c(r, s) = j["covariances"][k][static_cast<std::size_t>(r)][static_cast<std::size_t>(s)].get<double>();
    g.covariances.push_back(c);
  }
  return g;
}

/// Windows of clustered points: planes and blobs, like a LiDAR window.
mapping::WindowedPoints clustered_windows(std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int sizes[3] = {900, 1400, 333};
  const int clusters[3] = {4, 6, 3};
  mapping::WindowedPoints wp;
  wp.offsets.push_back(0);
  std::vector<Eigen::Vector3f> pts;
  for (int w = 0; w < 3; ++w) {
    std::vector<Eigen::Vector3d> c;
    std::vector<Eigen::Vector3d> s;
    for (int k = 0; k < clusters[w]; ++k) {
      c.emplace_back(3.0 * w + 4.0 * k, 2.0 * u(rng), 0.5 * u(rng));
      s.emplace_back(0.3 + 0.2 * std::abs(u(rng)), 0.1 + 0.2 * std::abs(u(rng)), 0.02 + 0.05 * std::abs(u(rng)));
    }
    for (int i = 0; i < sizes[w]; ++i) {
      const std::size_t k = static_cast<std::size_t>(i % clusters[w]);
      pts.push_back((c[k] + s[k].cwiseProduct(Eigen::Vector3d(g(rng), g(rng), g(rng)))).cast<float>());
    }
    wp.offsets.push_back(pts.size());
  }
  wp.points.resize(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) wp.points.col(static_cast<Eigen::Index>(i)) = pts[i];
  return wp;
}

class MappingFit : public ::testing::TestWithParam<test::BackendCase> {};

TEST_P(MappingFit, MatchesScikitLearnFromTheSameInitialisation) {
  rt::Runtime runtime(GetParam().options);
  const auto wp = clustered_windows(7);
  const int M = 5;
  mapping::EmConfig cfg;  // sklearn defaults: tol 1e-3, max_iter 100, reg_covar 1e-6
  const auto fits = mapping::fit_windows(runtime, wp, M, cfg);
  json spec;
  spec["fits"] = json::array();
  for (std::size_t w = 0; w < wp.windows(); ++w)
    spec["fits"].push_back({{"points", points_json(wp.points, static_cast<Eigen::Index>(wp.offsets[w]),
                                                   static_cast<Eigen::Index>(wp.offsets[w + 1]))},
                            {"n_components", fits[w].gmm.size()},
                            {"max_iter", cfg.max_iter},
                            {"tol", cfg.tol},
                            {"reg_covar", cfg.reg_covar},
                            {"init", gmm_init_json(fits[w].initial)}});
  std::string reason;
  const auto sk = run_sklearn(spec, &reason);
  if (!sk) GTEST_SKIP() << reason;
  for (std::size_t w = 0; w < wp.windows(); ++w) {
    const auto& r = (*sk)["fits"][w];
    const WindowGmm ref = gmm_from_json(r);
    EXPECT_EQ(fits[w].iterations, r["n_iter"].get<int>()) << "window " << w;
    EXPECT_EQ(fits[w].converged, r["converged"].get<bool>()) << "window " << w;
    EXPECT_NEAR(fits[w].mean_log_likelihood, r["lower_bound"].get<double>(), kSkLowerBoundAbsTol) << "window " << w;
    for (std::size_t k = 0; k < ref.size(); ++k) {
      EXPECT_NEAR(fits[w].gmm.weights[k], ref.weights[k], kSkWeightAbsTol) << w << "/" << k;
      EXPECT_LT((fits[w].gmm.means[k] - ref.means[k]).cwiseAbs().maxCoeff(), kSkMeanAbsTol_m) << w << "/" << k;
      EXPECT_LT((fits[w].gmm.covariances[k] - ref.covariances[k]).cwiseAbs().maxCoeff(),
                kSkCovRelTol * ref.covariances[k].cwiseAbs().maxCoeff())
          << w << "/" << k;
    }
  }
}

TEST_P(MappingFit, SyntheticScanWindowsMatchReferenceEm) {
  rt::Runtime runtime(GetParam().options);
  const Frame frame = mapping::synthetic_scan();
  mapping::MappingConfig cfg;
  const auto split = mapping::split_scan(frame, SensorModel{}, cfg);
  const auto wp = mapping::azimuth_windows(split.occupied, cfg.windows);
  const auto fits = mapping::fit_windows(runtime, wp, cfg.components, cfg.em);
  // The reference on three windows (it is slow), for the same start and iteration count.
  for (std::size_t w : {std::size_t{0}, std::size_t{4}, std::size_t{9}}) {
    const Points p = wp.points.middleCols(static_cast<Eigen::Index>(wp.offsets[w]),
                                          static_cast<Eigen::Index>(wp.offsets[w + 1] - wp.offsets[w]));
    const auto ref = reference::fit(reference::to_vectors(p), fits[w].initial, fits[w].iterations, cfg.em.tol,
                                    cfg.em.reg_covar, /*fixed_iterations=*/true);
    EXPECT_NEAR(fits[w].mean_log_likelihood, ref.mean_log_likelihood, 1e-3) << "window " << w;
    for (std::size_t k = 0; k < ref.gmm.size(); ++k) {
      EXPECT_NEAR(fits[w].gmm.weights[k], ref.gmm.weights[k], kRefWeightAbsTol) << w << "/" << k;
      EXPECT_LT((fits[w].gmm.means[k] - ref.gmm.means[k]).cwiseAbs().maxCoeff(), kRefMeanAbsTol_m) << w << "/" << k;
      EXPECT_LT((fits[w].gmm.covariances[k] - ref.gmm.covariances[k]).cwiseAbs().maxCoeff(),
                kRefCovRelTol * ref.gmm.covariances[k].cwiseAbs().maxCoeff())
          << w << "/" << k;
    }
  }
}

TEST_P(MappingFit, SyntheticScanGivesValidKeyframeGmms) {
  rt::Runtime runtime(GetParam().options);
  Frame frame = mapping::synthetic_scan();
  frame.T_W_S = Eigen::Translation3d(10.0, -5.0, 2.0) * Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ());
  mapping::MappingConfig cfg;
  const auto r = mapping::fit_scan(runtime, frame, SensorModel{}, cfg);
  const auto split = mapping::split_scan(frame, SensorModel{}, cfg);
  EXPECT_EQ(r.occupied.support, static_cast<std::uint64_t>(split.occupied.cols()));
  EXPECT_EQ(r.free.support, static_cast<std::uint64_t>(split.free.cols()));
  EXPECT_EQ(r.occupied.size(), 100u);
  EXPECT_EQ(r.free.size(), 100u);
  EXPECT_NO_THROW(mapping::validate_gmm(r.occupied, "occupied"));
  EXPECT_NO_THROW(mapping::validate_gmm(r.free, "free"));
  for (const auto& w : r.occupied_windows) EXPECT_TRUE(w.converged);
  // World frame: every free component lies at r_max from the sensor origin (within its spread).
  for (const auto& c : r.free.components) {
    const double d = (c.mean_vec().cast<double>() - frame.T_W_S.translation()).norm();
    EXPECT_NEAR(d, SensorModel{}.r_max_m, 0.5);
  }
  // The fitted density explains the occupied points far better than a broad Gaussian would.
  double ll = 0.0;
  for (Eigen::Index i = 0; i < split.occupied.cols(); i += 97)
    ll += mapping::log_density(r.occupied, frame.T_W_S * split.occupied.col(i).cast<double>());
  EXPECT_GT(ll / std::ceil(static_cast<double>(split.occupied.cols()) / 97.0), -1.0);
}

INSTANTIATE_TEST_SUITE_P(Backends, MappingFit, ::testing::ValuesIn(test::backend_cases()), test::backend_case_name);

// The CPU fit runs the split's blocks, the windows' loading and their EM loops
// in parallel: the keyframe must not depend on how many threads did it.
TEST(FitScanCpu, KeyframeIsBitIdenticalWhateverTheThreadCount) {
  const Frame frame = mapping::synthetic_scan();  // 28.8k beams: several split blocks
  mapping::MappingConfig cfg;
  auto fit = [&](int threads) {
    rt::RuntimeOptions o;
    o.backend = rt::BackendChoice::Cpu;
    o.threads = threads;
    rt::Runtime runtime(o);
    return mapping::fit_scan(runtime, frame, SensorModel{}, cfg);
  };
  auto same = [](const Gmm& a, const Gmm& b) {
    if (a.support != b.support || a.size() != b.size()) return false;
    for (std::size_t m = 0; m < a.size(); ++m)
      if (std::memcmp(&a.components[m], &b.components[m], sizeof(GaussianComponent)) != 0) return false;
    return true;
  };
  const auto one = fit(1);
  for (int threads : {2, 3}) {
    const auto r = fit(threads);
    EXPECT_TRUE(same(one.occupied, r.occupied)) << threads << " threads";
    EXPECT_TRUE(same(one.free, r.free)) << threads << " threads";
    ASSERT_EQ(one.occupied_windows.size(), r.occupied_windows.size());
    for (std::size_t w = 0; w < r.occupied_windows.size(); ++w)
      EXPECT_EQ(one.occupied_windows[w].iterations, r.occupied_windows[w].iterations);
    EXPECT_EQ(one.dropped_non_finite, r.dropped_non_finite);
    EXPECT_EQ(one.dropped_zero_range, r.dropped_zero_range);
  }
}

// Dense windows (more than em.max_points_per_component points per component) are fitted on an evenly spread subset: the
// merged mixtures must explain every point of the scan as well as the fit on all points does, keep
// the full supports, and leave VLP-16 scans (at most 2880 points per window) exactly as before.
TEST(FitScanCpu, DenseWindowsFittedOnASubsetExplainTheWholeScan) {
  mapping::SyntheticScanConfig dense;
  dense.beams = 128;
  dense.min_elevation_deg = -22.5;
  dense.max_elevation_deg = 22.5;
  dense.azimuth_samples = 1024;
  const Frame frame = mapping::synthetic_scan(dense);  // 131,072 beams
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = 2;
  rt::Runtime runtime(o);
  mapping::MappingConfig subset, all;
  all.em.max_points_per_component = 0;
  ASSERT_EQ(subset.em.max_points_per_component, 288u);
  const auto a = mapping::fit_scan(runtime, frame, SensorModel{}, subset);
  const auto b = mapping::fit_scan(runtime, frame, SensorModel{}, all);
  const auto split = mapping::split_scan(frame, SensorModel{}, subset);
  ASSERT_GT(split.occupied.cols(), 10 * 2880);  // every occupied window is subsampled
  EXPECT_EQ(a.occupied.support, static_cast<std::uint64_t>(split.occupied.cols()));
  EXPECT_EQ(a.free.support, static_cast<std::uint64_t>(split.free.cols()));
  for (const auto& w : a.occupied_windows) EXPECT_GT(w.points, 2880u);
  // Mean log-likelihood of every occupied (free) point under each fit.
  auto mean_ll = [](const Gmm& g, const Points& p) {
    double s = 0.0;
    for (Eigen::Index i = 0; i < p.cols(); ++i) s += mapping::log_density(g, p.col(i).cast<double>());
    return s / static_cast<double>(p.cols());
  };
  const double occ_subset = mean_ll(a.occupied, split.occupied), occ_all = mean_ll(b.occupied, split.occupied);
  const double free_subset = mean_ll(a.free, split.free), free_all = mean_ll(b.free, split.free);
  std::printf("dense scan, mean log-likelihood of all points: occupied %.4f (subset) vs %.4f (all), free %.4f vs %.4f\n",
              occ_subset, occ_all, free_subset, free_all);
  // A fit on 2880 evenly spread points of each window loses about 0.11 nats a point on this
  // scan's occupied mixture (-1.002 against -0.896); bounded at 0.15.
  EXPECT_GT(occ_subset, occ_all - 0.15);
  EXPECT_GT(free_subset, free_all - 0.15);

  // The paper's VLP-16 scan: no window exceeds 2880 points, so the limit changes nothing.
  const Frame vlp16 = mapping::synthetic_scan();
  const auto c = mapping::fit_scan(runtime, vlp16, SensorModel{}, subset);
  const auto d = mapping::fit_scan(runtime, vlp16, SensorModel{}, all);
  ASSERT_EQ(c.occupied.size(), d.occupied.size());
  ASSERT_EQ(c.free.size(), d.free.size());
  EXPECT_EQ(std::memcmp(c.occupied.components.data(), d.occupied.components.data(),
                        c.occupied.size() * sizeof(GaussianComponent)),
            0);
  EXPECT_EQ(std::memcmp(c.free.components.data(), d.free.components.data(), c.free.size() * sizeof(GaussianComponent)), 0);
  // Windowless (1 x 100), the paper's baseline: one window of the whole scan, 100 components, so
  // the limit (28,800 points) leaves it alone too.
  mapping::MappingConfig subset1 = subset, all1 = all;
  subset1.windows = all1.windows = 1;
  subset1.components = all1.components = 100;
  const auto e = mapping::fit_scan(runtime, vlp16, SensorModel{}, subset1);
  const auto f = mapping::fit_scan(runtime, vlp16, SensorModel{}, all1);
  ASSERT_EQ(e.occupied.size(), f.occupied.size());
  EXPECT_EQ(std::memcmp(e.occupied.components.data(), f.occupied.components.data(),
                        e.occupied.size() * sizeof(GaussianComponent)),
            0);
}

TEST(Merge, WeightsFollowEquationSixExactlyAndSumToOne) {
  Gmm a, b;
  a.support = 1234;
  b.support = 777;
  const float wa[3] = {0.5f, 0.3f, 0.2f};
  const float wb[2] = {0.9f, 0.1f};
  for (float w : wa) {
    GaussianComponent c{};
    c.cov[0] = c.cov[3] = c.cov[5] = 1.0f;
    c.weight = w;
    a.components.push_back(c);
  }
  for (float w : wb) {
    GaussianComponent c{};
    c.cov[0] = c.cov[3] = c.cov[5] = 2.0f;
    c.weight = w;
    b.components.push_back(c);
  }
  const Gmm m = mapping::merge(a, b);
  ASSERT_EQ(m.size(), 5u);
  EXPECT_EQ(m.support, 2011u);  // Eq. (5)
  double sum = 0.0;
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(m.components[k].weight, static_cast<float>(1234.0 * static_cast<double>(wa[k]) / 2011.0));  // Eq. (6)
    sum += static_cast<double>(m.components[k].weight);
  }
  for (std::size_t k = 0; k < 2; ++k) {
    EXPECT_EQ(m.components[3 + k].weight, static_cast<float>(777.0 * static_cast<double>(wb[k]) / 2011.0));
    EXPECT_EQ(m.components[3 + k].cov[0], 2.0f);
    sum += static_cast<double>(m.components[3 + k].weight);
  }
  EXPECT_NEAR(sum, 1.0, 1e-6);
  // An empty part contributes nothing.
  const Gmm parts[3] = {a, Gmm{}, b};
  const Gmm m3 = mapping::merge(parts);
  EXPECT_EQ(m3.size(), 5u);
  EXPECT_EQ(m3.components[4].weight, m.components[4].weight);
}

TEST(Merge, ScanFitWeightsAreTheWindowWeightsScaledBySupport) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  rt::Runtime runtime(o);
  const Frame frame = mapping::synthetic_scan();
  mapping::MappingConfig cfg;
  const auto r = mapping::fit_scan(runtime, frame, SensorModel{}, cfg);
  double sum = 0.0;
  std::size_t k = 0;
  for (const auto& w : r.occupied_windows) {
    double wsum = 0.0;
    for (int j = 0; j < w.components; ++j, ++k) wsum += static_cast<double>(r.occupied.components[k].weight);
    // Eq. (6): a window's merged weights sum to N_w / N*.
    EXPECT_NEAR(wsum, static_cast<double>(w.points) / static_cast<double>(r.occupied.support), 1e-6);
    sum += wsum;
  }
  EXPECT_NEAR(sum, 1.0, 1e-5);
}

TEST(Split, FarReturnsAndNoReturnsBecomeFreePointsAtRmax) {
  Frame f;
  f.points.resize(3, 6);
  const float nan = std::nanf("");
  f.points << 1, 10, nan, 0, 3, 0,  //
      0, 0, 0, 0, 4, 0,              //
      0, 0, 0, 0, 0, 5;              // ranges 1, 10, NaN, 0, 5, 5
  f.no_return_dirs.resize(3, 2);
  f.no_return_dirs << 0, 0, 0, 0, 2, 0;  // +z (not unit), and a zero direction
  mapping::MappingConfig cfg;
  const auto s = mapping::split_scan(f, SensorModel{}, cfg);
  ASSERT_EQ(s.occupied.cols(), 1);
  EXPECT_EQ(s.occupied.col(0), Eigen::Vector3f(1, 0, 0));
  ASSERT_EQ(s.free.cols(), 4);  // 10 m, two at exactly r_max (>= r_max is free), one no-return
  EXPECT_TRUE(s.free.col(0).isApprox(Eigen::Vector3f(5, 0, 0)));
  EXPECT_TRUE(s.free.col(1).isApprox(Eigen::Vector3f(3, 4, 0)));
  EXPECT_TRUE(s.free.col(3).isApprox(Eigen::Vector3f(0, 0, 5)));
  EXPECT_EQ(s.dropped_non_finite, 1u);
  EXPECT_EQ(s.dropped_zero_range, 2u);
}

TEST(Split, AzimuthWindowsAreConsecutiveSectors) {
  Points p(3, 360);
  for (int i = 0; i < 360; ++i) {
    const double a = ((i * 7) % 360) * 3.14159265358979 / 180.0;  // scrambled order
    p.col(i) = Eigen::Vector3f(static_cast<float>(std::cos(a)), static_cast<float>(std::sin(a)), 0.0f);
  }
  const auto wp = mapping::azimuth_windows(p, 4);
  ASSERT_EQ(wp.offsets, (std::vector<std::size_t>{0, 90, 180, 270, 360}));
  for (std::size_t w = 0; w < 4; ++w)
    for (std::size_t i = wp.offsets[w]; i < wp.offsets[w + 1]; ++i) {
      double a = std::atan2(wp.points(1, static_cast<Eigen::Index>(i)), wp.points(0, static_cast<Eigen::Index>(i)));
      if (a < -1e-9) a += 2.0 * 3.14159265358979;
      EXPECT_GE(a, static_cast<double>(w) * 3.14159265358979 / 2.0 - 1e-6);
      EXPECT_LT(a, static_cast<double>(w + 1) * 3.14159265358979 / 2.0 - 1e-6);
    }
}

// Several sort blocks (the sort runs in blocks of 4096 points in parallel): the output is a
// permutation of the input, in azimuth order up to a sector's width, points of the same azimuth
// keep their scan order, and the result is the same alone or in a batch and on 1 or 2 threads.
TEST(Split, AzimuthWindowsAreAStableSortWhateverTheThreadCount) {
  constexpr int kDirs = 3001, kRanges = 4;  // 12,004 points: three blocks and a partial one
  Points p(3, kDirs * kRanges);
  std::vector<int> dir_of(static_cast<std::size_t>(p.cols()));
  for (int i = 0; i < p.cols(); ++i) {
    // Scrambled directions (a, b) with small integer coordinates, each at ranges 1..4 spread over
    // the scan: k * (a, b) has exactly the pseudo-angle of (a, b), so same-azimuth points tie.
    const int d = static_cast<int>((static_cast<long>(i) * 1237) % kDirs);
    const int k = 1 + (i / kDirs + d) % kRanges;
    const int a = (d % 61) - 30, b = (d / 61) - 24;
    const int aa = (a == 0 && b == 0) ? 1 : a;
    p.col(i) = Eigen::Vector3f(static_cast<float>(k * aa), static_cast<float>(k * b), static_cast<float>(d));  // z = d: unique points
    dir_of[static_cast<std::size_t>(i)] = d;
  }
  auto azimuth = [](const Eigen::Vector3f& q) {
    double a = std::atan2(static_cast<double>(q.y()), static_cast<double>(q.x()));
    return a < 0.0 ? a + 2.0 * 3.14159265358979 : a;
  };
  auto run = [&](int threads, bool batch) {
    tbb::task_arena arena(threads);
    return arena.execute([&] {
      if (!batch) return mapping::azimuth_windows(p, 10);
      const Points other = p.leftCols(777);
      const Points* parts[] = {&other, &p};
      auto wp = mapping::azimuth_windows(parts, 10);
      mapping::WindowedPoints second;
      second.points = wp.points.rightCols(p.cols());
      for (std::size_t w = 10; w < wp.offsets.size(); ++w) second.offsets.push_back(wp.offsets[w] - 777);
      return second;
    });
  };
  const auto one = run(1, false);
  ASSERT_EQ(one.points.cols(), p.cols());
  ASSERT_EQ(one.offsets.size(), 11u);
  for (std::size_t w = 0; w <= 10; ++w) EXPECT_EQ(one.offsets[w], w * static_cast<std::size_t>(p.cols()) / 10);
  // A permutation: every input point once (coordinates identify a point: (direction, range)).
  std::map<std::tuple<float, float, float>, int> seen;
  for (Eigen::Index i = 0; i < p.cols(); ++i) ++seen[{p(0, i), p(1, i), p(2, i)}];
  for (Eigen::Index i = 0; i < one.points.cols(); ++i) --seen[{one.points(0, i), one.points(1, i), one.points(2, i)}];
  for (const auto& [q, c] : seen) ASSERT_EQ(c, 0);
  // Azimuth order, to within two sectors of the diamond angle (at most 2 pi / 4096 * pi / 2 each).
  const double slack = 2.0 * 2.0 * 3.14159265358979 / 4096.0 * 1.6;
  for (Eigen::Index i = 1; i < one.points.cols(); ++i)
    ASSERT_GE(azimuth(one.points.col(i)), azimuth(one.points.col(i - 1)) - slack) << i;
  // Stable: the points of one direction come in their scan order.
  std::map<int, Eigen::Index> last_input_index;
  std::map<std::tuple<float, float, float>, Eigen::Index> input_index;
  for (Eigen::Index i = 0; i < p.cols(); ++i) input_index[{p(0, i), p(1, i), p(2, i)}] = i;
  for (Eigen::Index i = 0; i < one.points.cols(); ++i) {
    const Eigen::Index src = input_index[{one.points(0, i), one.points(1, i), one.points(2, i)}];
    const int d = dir_of[static_cast<std::size_t>(src)];
    const auto it = last_input_index.find(d);
    if (it != last_input_index.end()) {
      ASSERT_GT(src, it->second) << "direction " << d << " out of scan order";
    }
    last_input_index[d] = src;
  }
  EXPECT_EQ(static_cast<int>(last_input_index.size()), kDirs);
  for (const auto& [threads, batch] : {std::pair{2, false}, std::pair{1, true}, std::pair{2, true}}) {
    const auto r = run(threads, batch);
    EXPECT_EQ(r.offsets, one.offsets) << threads << " threads, batch " << batch;
    ASSERT_EQ(r.points.cols(), one.points.cols());
    EXPECT_EQ(std::memcmp(r.points.data(), one.points.data(), sizeof(float) * static_cast<std::size_t>(r.points.size())), 0)
        << threads << " threads, batch " << batch;
  }
}

// Well-separated clusters of uneven sizes (1 to 333 points, not multiples of the grouping's four
// quarters), in scrambled order: k-means++ puts one centre in each and the initial GMM is each
// cluster's sample weight, mean and (biased) covariance plus reg_covar, as scikit-learn's
// _estimate_gaussian_parameters on the hard assignment.
TEST(Kmeans, SeparatedClustersGiveTheirSampleStatistics) {
  const std::vector<int> sizes = {1, 2, 37, 100, 333, 58};
  const int K = static_cast<int>(sizes.size());
  std::mt19937 rng(7);
  std::normal_distribution<float> noise(0.0f, 0.05f);
  std::vector<std::pair<int, Eigen::Vector3f>> pts;
  for (int k = 0; k < K; ++k)
    for (int j = 0; j < sizes[static_cast<std::size_t>(k)]; ++j)
      pts.push_back({k, Eigen::Vector3f(20.0f * static_cast<float>(k) + noise(rng), 7.0f * static_cast<float>(k % 2) + noise(rng),
                                        -3.0f * static_cast<float>(k % 3) + noise(rng))});
  std::shuffle(pts.begin(), pts.end(), rng);
  Points p(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) p.col(static_cast<Eigen::Index>(i)) = pts[i].second;
  mapping::EmConfig cfg;
  const auto g = mapping::initialise_kmeanspp(p, K, cfg, 3);
  ASSERT_EQ(static_cast<int>(g.size()), K);
  // Each cluster's sample count, mean and biased covariance + reg_covar.
  std::vector<double> count(static_cast<std::size_t>(K), 0.0);
  std::vector<Eigen::Vector3d> mean(static_cast<std::size_t>(K), Eigen::Vector3d::Zero());
  std::vector<Eigen::Matrix3d> cov(static_cast<std::size_t>(K), Eigen::Matrix3d::Zero());
  for (const auto& [lab, q] : pts) {
    count[static_cast<std::size_t>(lab)] += 1.0;
    mean[static_cast<std::size_t>(lab)] += q.cast<double>();
  }
  for (int k = 0; k < K; ++k) mean[static_cast<std::size_t>(k)] /= count[static_cast<std::size_t>(k)];
  for (const auto& [lab, q] : pts) {
    const Eigen::Vector3d d = q.cast<double>() - mean[static_cast<std::size_t>(lab)];
    cov[static_cast<std::size_t>(lab)] += d * d.transpose();
  }
  for (int k = 0; k < K; ++k) {
    cov[static_cast<std::size_t>(k)] /= count[static_cast<std::size_t>(k)];
    cov[static_cast<std::size_t>(k)].diagonal().array() += cfg.reg_covar;
  }
  std::vector<int> matched(static_cast<std::size_t>(K), 0);
  const double n = static_cast<double>(pts.size());
  for (int c = 0; c < K; ++c) {
    const auto cc = static_cast<std::size_t>(c);
    // The cluster whose sample mean this component has.
    int k = -1;
    for (int cand = 0; cand < K && k < 0; ++cand) {
      const Eigen::Vector3d& m = mean[static_cast<std::size_t>(cand)];
      if ((m - g.means[cc]).norm() < 1e-9 * (1.0 + m.norm())) k = cand;
    }
    ASSERT_GE(k, 0) << "component " << c << " is no cluster's sample mean";
    const auto kk = static_cast<std::size_t>(k);
    ++matched[kk];
    EXPECT_LT((g.covariances[cc] - cov[kk]).norm(), 1e-9 * (1.0 + cov[kk].norm())) << "cluster " << k;
    EXPECT_NEAR(g.weights[cc], count[kk] / n, 1e-12) << "cluster " << k;
  }
  for (int k = 0; k < K; ++k) EXPECT_EQ(matched[static_cast<std::size_t>(k)], 1) << "cluster " << k;
}

// The runtime's k-means entry point refuses what its CPU body cannot do: more centres than points,
// no centre, fewer uniforms than centres.
TEST(Kmeans, RuntimeEntryPointRefusesBadSizes) {
  const std::vector<float> xyz = {0.0f, 0.0f, 0.0f, 1.0f, 0.0f, 0.0f, 0.0f, 2.0f, 0.0f};
  const std::vector<double> u = {0.1, 0.5, 0.9, 0.3};
  EXPECT_THROW(rt::kmeans(xyz.data(), 3, 4, u, 5, 1e-15), std::invalid_argument);
  EXPECT_THROW(rt::kmeans(xyz.data(), 3, 0, u, 5, 1e-15), std::invalid_argument);
  EXPECT_THROW(rt::kmeans(xyz.data(), 3, 3, std::span(u).first(2), 5, 1e-15), std::invalid_argument);
  // Three points, three centres: each its own cluster, nk = 1 + epsilon, zero scatter.
  const rt::KMeansMoments m = rt::kmeans(xyz.data(), 3, 3, u, 5, 1e-15);
  ASSERT_EQ(m.nk.size(), 3u);
  EXPECT_FALSE(m.any_empty);
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_DOUBLE_EQ(m.nk[k], 1.0 + 1e-15);
    EXPECT_LT(m.scatter[k].norm(), 1e-20);  // zero up to the rounding of sum x x^T - n mu mu^T
  }
}

TEST(Velodyne, HeldOutLikelihoodIsCloseToScikitLearn) {
  GMMX_SHARED_DATA_OR_SKIP(path, "velodyne-hdl32/251370668.pcd");
  const auto cloud = io::read_point_cloud(path);
  // Occupied points of a 20 m mapping range (the HDL-32 scan is sparse within 5 m); every 5th
  // point is held out.
  mapping::MappingConfig cfg;
  SensorModel sensor;
  sensor.r_max_m = 20.0;
  Frame frame;
  frame.points = cloud.points;
  const auto split = mapping::split_scan(frame, sensor, cfg);
  std::vector<Eigen::Index> train_idx, test_idx;
  for (Eigen::Index i = 0; i < split.occupied.cols(); ++i) (i % 5 == 4 ? test_idx : train_idx).push_back(i);
  Points train(3, static_cast<Eigen::Index>(train_idx.size())), held(3, static_cast<Eigen::Index>(test_idx.size()));
  for (std::size_t i = 0; i < train_idx.size(); ++i) train.col(static_cast<Eigen::Index>(i)) = split.occupied.col(train_idx[i]);
  for (std::size_t i = 0; i < test_idx.size(); ++i) held.col(static_cast<Eigen::Index>(i)) = split.occupied.col(test_idx[i]);
  const auto wp = mapping::azimuth_windows(train, cfg.windows);
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  rt::Runtime runtime(o);
  const auto fits = mapping::fit_windows(runtime, wp, cfg.components, cfg.em);
  json spec;
  spec["fits"] = json::array();
  std::vector<Gmm> ours, theirs;
  for (std::size_t w = 0; w < wp.windows(); ++w) {
    spec["fits"].push_back({{"points", points_json(wp.points, static_cast<Eigen::Index>(wp.offsets[w]),
                                                   static_cast<Eigen::Index>(wp.offsets[w + 1]))},
                            {"n_components", cfg.components},
                            {"max_iter", cfg.em.max_iter},
                            {"tol", cfg.em.tol},
                            {"reg_covar", cfg.em.reg_covar},
                            {"random_state", 0},
                            {"init", nullptr}});
    ours.push_back(mapping::to_gmm(fits[w].gmm, fits[w].points));
  }
  std::string reason;
  const auto sk = run_sklearn(spec, &reason);
  if (!sk) GTEST_SKIP() << reason;
  for (std::size_t w = 0; w < wp.windows(); ++w)
    theirs.push_back(mapping::to_gmm(gmm_from_json((*sk)["fits"][w]), fits[w].points));
  const Gmm g_ours = mapping::merge(ours), g_theirs = mapping::merge(theirs);  // Eqs. (5)-(6)
  mapping::validate_gmm(g_ours, "gmmx fit");
  double ll_ours = 0.0, ll_theirs = 0.0;
  for (Eigen::Index i = 0; i < held.cols(); ++i) {
    ll_ours += mapping::log_density(g_ours, held.col(i).cast<double>());
    ll_theirs += mapping::log_density(g_theirs, held.col(i).cast<double>());
  }
  ll_ours /= static_cast<double>(held.cols());
  ll_theirs /= static_cast<double>(held.cols());
  std::printf("held-out mean log-likelihood on %ld points: gmmx %.4f, scikit-learn %.4f nats\n",
              static_cast<long>(held.cols()), ll_ours, ll_theirs);
  EXPECT_GT(ll_ours, ll_theirs - kHeldOutMarginNats);
}

}  // namespace
}  // namespace gmmx
