// The windowed EM kernel (runtime/em_step.h) on every backend against the double-precision
// reference E-step (tests/reference/em_reference.h), and the EM loop (pipeline/mapping/em_fit.h)
// against the reference EM for the same initialisation and iteration count.
#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "pipeline/mapping/em_fit.h"
#include "reference/em_reference.h"
#include "runtime/em_step.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

using mapping::WindowGmm;

// Responsibilities are float32 (relative error ~1e-7 each); sums over a window of <= 1500 points
// in float partials of 64 points carry a relative error well below 1e-5.
constexpr double kNkRelTol = 2e-5;
// Mean from float statistics about the float mean: error ~ 1e-6 of the component's extent (<= 2 m).
constexpr double kMeanAbsTol_m = 2e-5;
// Covariance entries relative to the largest entry of the reference covariance.
constexpr double kCovRelTol = 1e-4;
// Plus float rounding of squared deviations of up to ~0.3 m (a window of one point has covariance 0).
constexpr double kCovAbsTol_m2 = 1e-8;
// Mean log-likelihood per point: float log-sum-exp, ~1e-6 nats per point.
constexpr double kMeanLogLikAbsTol = 2e-5;
// After many EM iterations the float kernel and the double reference drift apart by the
// conditioning of EM; 20 iterations on well-separated clusters stay within these.
constexpr double kFitMeanAbsTol_m = 1e-4;
constexpr double kFitCovRelTol = 1e-3;
constexpr double kFitWeightAbsTol = 1e-4;
// The mean log-likelihood after those 20 iterations, relative: it sums the same drift over every
// point (PoCL measured 3.4e-5 relative, 1.15e-4 nats per point, on window 1 when the case runs alone).
constexpr double kFitMeanLogLikRelTol = 1e-4;

struct TestWindow {
  Points points;
  WindowGmm gmm;  // parameters to evaluate (perturbed from the generating mixture)
};

/// n points from K anisotropic clusters around `offset`, and a perturbed K-component mixture.
TestWindow make_window(std::uint32_t seed, int n, int K, const Eigen::Vector3d& offset) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g01(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> centres(static_cast<std::size_t>(K));
  std::vector<Eigen::Matrix3d> shape(static_cast<std::size_t>(K));
  for (int k = 0; k < K; ++k) {
    centres[static_cast<std::size_t>(k)] = offset + Eigen::Vector3d(2.0 * u(rng), 2.0 * u(rng), 0.5 * u(rng));
    Eigen::Matrix3d a = Eigen::Matrix3d::Random() * 0.1;
    a.diagonal() += Eigen::Vector3d(0.2, 0.1, 0.02);
    shape[static_cast<std::size_t>(k)] = a;
  }
  TestWindow w;
  w.points.resize(3, n);
  for (int i = 0; i < n; ++i) {
    const std::size_t k = static_cast<std::size_t>(i % K);
    const Eigen::Vector3d z(g01(rng), g01(rng), g01(rng));
    w.points.col(i) = (centres[k] + shape[k] * z).cast<float>();
  }
  for (int k = 0; k < K; ++k) {
    const std::size_t kk = static_cast<std::size_t>(k);
    w.gmm.weights.push_back(1.0 + 0.3 * u(rng));
    w.gmm.means.push_back(centres[kk] + Eigen::Vector3d(0.1 * u(rng), 0.1 * u(rng), 0.05 * u(rng)));
    Eigen::Matrix3d c = shape[kk] * shape[kk].transpose() * (1.0 + 0.5 * std::abs(u(rng)));
    c.diagonal().array() += 1e-4;
    w.gmm.covariances.push_back(c);
  }
  double s = 0.0;
  for (double v : w.gmm.weights) s += v;
  for (double& v : w.gmm.weights) v /= s;
  return w;
}

/// (double)(float)x through a volatile (GCC 12's SLP vectoriser folds the round trip away).
double round_to_float(double x) {
  volatile float f = static_cast<float>(x);
  return static_cast<double>(f);
}

/// Builds the batch and constants the way the pipeline does (centre = float mean of the window).
struct Built {
  rt::EmBatch batch;
  std::vector<float> constants;
  std::vector<Eigen::Vector3d> centre;
  std::vector<Eigen::Vector3d> mean_f;  // float component means, window-local
};

Built build(const std::vector<TestWindow>& ws) {
  Built b;
  std::uint32_t po = 0, co = 0;
  for (const auto& w : ws) {
    rt::EmWindow ew;
    ew.point_offset = po;
    ew.point_count = static_cast<std::uint32_t>(w.points.cols());
    ew.component_offset = co;
    ew.component_count = static_cast<std::uint32_t>(w.gmm.size());
    const Eigen::Vector3d cd = w.points.cast<double>().rowwise().mean();
    const Eigen::Vector3d cr(round_to_float(cd.x()), round_to_float(cd.y()), round_to_float(cd.z()));
    const Eigen::Vector3f c = cr.cast<float>();
    for (int k = 0; k < 3; ++k) ew.centre[k] = c[k];
    b.centre.push_back(cr);
    for (Eigen::Index i = 0; i < w.points.cols(); ++i) {
      b.batch.x.push_back(w.points(0, i));
      b.batch.y.push_back(w.points(1, i));
      b.batch.z.push_back(w.points(2, i));
    }
    for (std::size_t k = 0; k < w.gmm.size(); ++k) {
      const Eigen::Matrix3d L = w.gmm.covariances[k].llt().matrixL();
      const Eigen::Matrix3d A = L.inverse();
      const Eigen::Vector3d md = w.gmm.means[k] - cr;
      const Eigen::Vector3d mr(round_to_float(md.x()), round_to_float(md.y()), round_to_float(md.z()));
      const Eigen::Vector3f m = mr.cast<float>();
      b.mean_f.push_back(mr);
      const double log_det_u = -std::log(L.determinant());
      const float vals[10] = {m.x(),
                              m.y(),
                              m.z(),
                              static_cast<float>(A(0, 0)),
                              static_cast<float>(A(1, 0)),
                              static_cast<float>(A(2, 0)),
                              static_cast<float>(A(1, 1)),
                              static_cast<float>(A(2, 1)),
                              static_cast<float>(A(2, 2)),
                              static_cast<float>(std::log(w.gmm.weights[k]) + log_det_u -
                                                 1.5 * std::log(2.0 * 3.14159265358979323846))};
      b.constants.insert(b.constants.end(), vals, vals + 10);
    }
    b.batch.windows.push_back(ew);
    po += ew.point_count;
    co += ew.component_count;
  }
  return b;
}

std::vector<TestWindow> test_windows(const Eigen::Vector3d& offset) {
  // Sizes around the 64-point block and the 512-point chunk, and a single-point window.
  return {make_window(1, 1500, 10, offset), make_window(2, 37, 3, offset + Eigen::Vector3d(5, 0, 0)),
          make_window(3, 513, 7, offset + Eigen::Vector3d(0, 5, 0)), make_window(4, 1, 1, offset),
          make_window(5, 640, 10, offset - Eigen::Vector3d(3, 3, 0))};
}

/// The test windows' points back to back as fit_windows takes them.
mapping::WindowedPoints windowed_points(const std::vector<TestWindow>& ws) {
  mapping::WindowedPoints wp;
  wp.offsets.push_back(0);
  Eigen::Index total = 0;
  for (const auto& w : ws) total += w.points.cols();
  wp.points.resize(3, total);
  for (const auto& w : ws) {
    wp.points.middleCols(static_cast<Eigen::Index>(wp.offsets.back()), w.points.cols()) = w.points;
    wp.offsets.push_back(wp.offsets.back() + static_cast<std::size_t>(w.points.cols()));
  }
  return wp;
}

/// The test windows' perturbed mixtures, as fit_windows' init.
std::vector<WindowGmm> initial_mixtures(const std::vector<TestWindow>& ws) {
  std::vector<WindowGmm> init;
  for (const auto& w : ws) init.push_back(w.gmm);
  return init;
}

class EmStepParity : public ::testing::TestWithParam<test::BackendCase> {};

void expect_stats_match(const Built& b, const std::vector<TestWindow>& ws, const rt::EmStatistics& st) {
  std::size_t comp = 0;
  for (std::size_t w = 0; w < ws.size(); ++w) {
    const auto x = reference::to_vectors(ws[w].points);
    const auto e = reference::e_step(x, ws[w].gmm);
    const auto mstep = reference::m_step(x, e, 0.0);  // weighted mean and covariance, about the mean
    EXPECT_NEAR(st.log_likelihood[w] / static_cast<double>(x.size()), e.log_likelihood / static_cast<double>(x.size()),
                kMeanLogLikAbsTol)
        << "window " << w;
    for (std::size_t k = 0; k < ws[w].gmm.size(); ++k, ++comp) {
      const double* s = st.component.data() + comp * GMMX_EM_STAT_STRIDE;
      EXPECT_NEAR(s[0], e.nk[k], kNkRelTol * std::max(1.0, e.nk[k])) << "window " << w << " component " << k;
      if (e.nk[k] < 1e-3) continue;  // mean and covariance of a component without support are noise
      // Reference mean and covariance of the responsibilities, absolute frame.
      const Eigen::Vector3d mu_ref = mstep.means[k];
      const Eigen::Matrix3d cov_ref = mstep.covariances[k];
      const Eigen::Vector3d delta = Eigen::Vector3d(s[1], s[2], s[3]) / s[0];
      const Eigen::Vector3d mu = b.centre[w] + b.mean_f[comp] + delta;
      Eigen::Matrix3d s2;
      s2 << s[4], s[5], s[6], s[5], s[7], s[8], s[6], s[8], s[9];
      const Eigen::Matrix3d cov = s2 / s[0] - delta * delta.transpose();
      EXPECT_LT((mu - mu_ref).cwiseAbs().maxCoeff(), kMeanAbsTol_m) << "window " << w << " component " << k;
      EXPECT_LT((cov - cov_ref).cwiseAbs().maxCoeff(), kCovRelTol * cov_ref.cwiseAbs().maxCoeff() + kCovAbsTol_m2)
          << "window " << w << " component " << k << "\n" << cov << "\nvs\n" << cov_ref;
    }
  }
}

/// One em_step over every test window around offset, against the reference E-step.
void expect_em_step_matches_reference(const rt::RuntimeOptions& options, const Eigen::Vector3d& offset) {
  rt::Runtime runtime(options);
  const auto ws = test_windows(offset);
  const Built b = build(ws);
  rt::EmStatistics st;
  const std::vector<std::uint32_t> active = {0, 1, 2, 3, 4};
  rt::em_step(runtime, b.batch, b.constants, active, st);
  expect_stats_match(b, ws, st);
}

TEST_P(EmStepParity, StatisticsMatchReferenceEStep) {
  expect_em_step_matches_reference(GetParam().options, Eigen::Vector3d(10, -20, 1));
}

TEST_P(EmStepParity, FarFromOriginKeepsAccuracy) {
  // 1e5 m from the origin, float spacing is 8 mm: the window-centre shift keeps statistics exact
  // relative to the points as stored.
  expect_em_step_matches_reference(GetParam().options, Eigen::Vector3d(1e5, -1e5, 30));
}

TEST_P(EmStepParity, InactiveWindowsAreLeftAlone) {
  rt::Runtime runtime(GetParam().options);
  const auto ws = test_windows(Eigen::Vector3d::Zero());
  const Built b = build(ws);
  rt::EmStatistics st;
  st.component.assign(b.constants.size(), -7.0);
  st.log_likelihood.assign(ws.size(), -7.0);
  const std::vector<std::uint32_t> active = {2, 0};
  rt::em_step(runtime, b.batch, b.constants, active, st);
  EXPECT_EQ(st.log_likelihood[1], -7.0);
  EXPECT_EQ(st.log_likelihood[4], -7.0);
  EXPECT_NE(st.log_likelihood[0], -7.0);
  EXPECT_NE(st.log_likelihood[2], -7.0);
  const std::size_t w1 = b.batch.windows[1].component_offset * GMMX_EM_STAT_STRIDE;
  EXPECT_EQ(st.component[w1], -7.0);
}

TEST_P(EmStepParity, EmFitRunsEachWindowsStepsUntilItsMStepStops) {
  // Constants fixed (prepare writes nothing), so every iteration of a window must see the
  // statistics of one batched em_step launch; window w's M-step stops it after w + 1 iterations.
  rt::Runtime runtime(GetParam().options);
  const auto ws = test_windows(Eigen::Vector3d(2, -3, 1));
  const Built b = build(ws);
  const std::vector<std::uint32_t> all = {0, 1, 2, 3, 4};
  rt::EmStatistics expected;
  rt::em_step(runtime, b.batch, b.constants, all, expected);
  constexpr int kMaxIter = 3;
  std::vector<int> initialised(ws.size(), 0), prepared(ws.size(), 0), m_steps(ws.size(), 0);
  std::vector<std::vector<double>> seen_stats(ws.size());
  std::vector<double> seen_ll(ws.size(), 0.0);
  const rt::EmWindowSteps steps{
      [&](std::uint32_t w) { ++initialised[w]; },
      [&](std::uint32_t w) { ++prepared[w]; },
      [&](std::uint32_t w, int it, const rt::EmStatistics& st) {
        EXPECT_EQ(it, ++m_steps[w]) << "window " << w;
        const auto& win = b.batch.windows[w];
        const auto first = st.component.begin() + std::ptrdiff_t{win.component_offset} * GMMX_EM_STAT_STRIDE;
        std::vector<double> mine(first, first + std::ptrdiff_t{win.component_count} * GMMX_EM_STAT_STRIDE);
        if (it > 1) {
          EXPECT_EQ(mine, seen_stats[w]) << "window " << w << " iteration " << it;
        }
        seen_stats[w] = std::move(mine);
        seen_ll[w] = st.log_likelihood[w];
        return it < static_cast<int>(w) + 1;
      }};
  const std::vector<std::uint32_t> order = {3, 0, 4, 1, 2};
  rt::em_fit(runtime, b.batch, order, kMaxIter, b.constants, steps);
  for (std::size_t w = 0; w < ws.size(); ++w) {
    EXPECT_EQ(initialised[w], 1) << "window " << w;
    EXPECT_EQ(m_steps[w], std::min<int>(static_cast<int>(w) + 1, kMaxIter)) << "window " << w;
    EXPECT_EQ(prepared[w], m_steps[w]) << "window " << w;
    const auto& win = b.batch.windows[w];
    const auto first = expected.component.begin() + std::ptrdiff_t{win.component_offset} * GMMX_EM_STAT_STRIDE;
    const std::vector<double> batched(first, first + std::ptrdiff_t{win.component_count} * GMMX_EM_STAT_STRIDE);
    EXPECT_EQ(seen_stats[w], batched) << "window " << w;
    EXPECT_EQ(seen_ll[w], expected.log_likelihood[w]) << "window " << w;
  }
  const std::vector<std::uint32_t> twice = {1, 1};
  EXPECT_THROW(rt::em_fit(runtime, b.batch, twice, kMaxIter, b.constants, steps), std::invalid_argument);
  const std::vector<std::uint32_t> missing = {5};
  EXPECT_THROW(rt::em_fit(runtime, b.batch, missing, kMaxIter, b.constants, steps), std::invalid_argument);
}

TEST_P(EmStepParity, FitMatchesReferenceEmForSameInitAndIterations) {
  rt::Runtime runtime(GetParam().options);
  const auto ws = test_windows(Eigen::Vector3d(3, 4, -1));
  const mapping::WindowedPoints wp = windowed_points(ws);
  const std::vector<WindowGmm> init = initial_mixtures(ws);
  mapping::EmConfig cfg;
  cfg.max_iter = 20;
  cfg.reg_covar = 1e-6;
  const auto fits = mapping::fit_windows(runtime, wp, 10, cfg, &init, /*fixed_iterations=*/true);
  ASSERT_EQ(fits.size(), ws.size());
  for (std::size_t w = 0; w < ws.size(); ++w) {
    const auto x = reference::to_vectors(ws[w].points);
    const auto ref = reference::fit(x, ws[w].gmm, cfg.max_iter, cfg.tol, cfg.reg_covar, true);
    EXPECT_EQ(fits[w].iterations, ref.iterations);
    EXPECT_NEAR(fits[w].mean_log_likelihood, ref.mean_log_likelihood,
                kFitMeanLogLikRelTol * std::abs(ref.mean_log_likelihood))
        << "window " << w;
    for (std::size_t k = 0; k < ref.gmm.size(); ++k) {
      EXPECT_NEAR(fits[w].gmm.weights[k], ref.gmm.weights[k], kFitWeightAbsTol) << w << "/" << k;
      EXPECT_LT((fits[w].gmm.means[k] - ref.gmm.means[k]).cwiseAbs().maxCoeff(), kFitMeanAbsTol_m) << w << "/" << k;
      EXPECT_LT((fits[w].gmm.covariances[k] - ref.gmm.covariances[k]).cwiseAbs().maxCoeff(),
                kFitCovRelTol * ref.gmm.covariances[k].cwiseAbs().maxCoeff())
          << w << "/" << k;
    }
  }
}

TEST_P(EmStepParity, ConvergedIterationCountMatchesReference) {
  rt::Runtime runtime(GetParam().options);
  const auto w = make_window(11, 1200, 6, Eigen::Vector3d(1, 2, 3));
  mapping::WindowedPoints wp{w.points, {0, static_cast<std::size_t>(w.points.cols())}};
  const std::vector<WindowGmm> init = {w.gmm};
  mapping::EmConfig cfg;  // tol 1e-3, max_iter 100
  const auto fits = mapping::fit_windows(runtime, wp, 6, cfg, &init);
  const auto ref = reference::fit(reference::to_vectors(w.points), w.gmm, cfg.max_iter, cfg.tol, cfg.reg_covar);
  ASSERT_TRUE(ref.converged);
  EXPECT_TRUE(fits[0].converged);
  EXPECT_EQ(fits[0].iterations, ref.iterations);
}

TEST_P(EmStepParity, DeviceLoopStopsEachWindowWhereTheCpuBodyStops) {
  // On OpenCL with fp64 the whole loop runs on the device (rt::EmDeviceLoop); the CPU body's host
  // steps are the reference: every window stops at the same iteration with the same convergence
  // flag, its parameters within the tolerances of the fits against the double reference.
  rt::Runtime runtime(GetParam().options);
  rt::Runtime cpu(test::cpu_options(2));
  const auto ws = test_windows(Eigen::Vector3d(-4, 2, 1));
  const mapping::WindowedPoints wp = windowed_points(ws);
  const std::vector<WindowGmm> init = initial_mixtures(ws);
  for (const int max_iter : {100, 3}) {
    mapping::EmConfig cfg;  // tol 1e-3
    cfg.max_iter = max_iter;
    runtime.profiler().reset();
    const auto got = mapping::fit_windows(runtime, wp, 10, cfg, &init);
    const auto ref = mapping::fit_windows(cpu, wp, 10, cfg, &init);
    ASSERT_EQ(got.size(), ref.size());
    std::set<int> stops;
    int converged = 0;
    for (std::size_t w = 0; w < ref.size(); ++w) {
      const std::string where = "max_iter " + std::to_string(max_iter) + " window " + std::to_string(w);
      EXPECT_EQ(got[w].iterations, ref[w].iterations) << where;
      EXPECT_EQ(got[w].converged, ref[w].converged) << where;
      EXPECT_NEAR(got[w].mean_log_likelihood, ref[w].mean_log_likelihood,
                  kFitMeanLogLikRelTol * std::abs(ref[w].mean_log_likelihood))
          << where;
      ASSERT_EQ(got[w].gmm.size(), ref[w].gmm.size()) << where;
      for (std::size_t k = 0; k < ref[w].gmm.size(); ++k) {
        EXPECT_NEAR(got[w].gmm.weights[k], ref[w].gmm.weights[k], kFitWeightAbsTol) << where << "/" << k;
        EXPECT_LT((got[w].gmm.means[k] - ref[w].gmm.means[k]).cwiseAbs().maxCoeff(), kFitMeanAbsTol_m) << where << "/" << k;
        EXPECT_LE((got[w].gmm.covariances[k] - ref[w].gmm.covariances[k]).cwiseAbs().maxCoeff(),
                  kFitCovRelTol * ref[w].gmm.covariances[k].cwiseAbs().maxCoeff())
            << where << "/" << k;
      }
      stops.insert(ref[w].iterations);
      converged += ref[w].converged ? 1 : 0;
    }
    if (max_iter == 100) {
      // The case exercises per-window stopping: windows converge at different iterations.
      EXPECT_GE(stops.size(), 2u);
      EXPECT_EQ(converged, static_cast<int>(ref.size()));
    } else {
      EXPECT_LT(converged, static_cast<int>(ref.size()));
    }
    const auto device = runtime.device();
    if (runtime.backend() == rt::BackendKind::OpenCL && device && device->fp64) {
      const auto stats = runtime.profiler().stats();
      EXPECT_TRUE(std::any_of(stats.begin(), stats.end(), [](const auto& st) { return st.name == "em_fit"; }))
          << "the fit did not run the device loop";
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, EmStepParity, ::testing::ValuesIn(test::backend_cases()), test::backend_case_name);

TEST(EmStepCpu, DeterministicWhateverTheThreadCount) {
  const auto ws = test_windows(Eigen::Vector3d(1, 1, 1));
  const Built b = build(ws);
  const std::vector<std::uint32_t> active = {0, 1, 2, 3, 4};
  rt::EmStatistics s1, s2;
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = 1;
  rt::Runtime r1(o);
  o.threads = 2;
  rt::Runtime r2(o);
  rt::em_step(r1, b.batch, b.constants, active, s1);
  rt::em_step(r2, b.batch, b.constants, active, s2);
  EXPECT_EQ(s1.component, s2.component);
  EXPECT_EQ(s1.log_likelihood, s2.log_likelihood);
}

TEST(EmStepCpu, PerWindowStepIsBitIdenticalToTheBatchedLaunchWithOrWithoutNestedChunks) {
  // rt::em_fit on the CPU runs each window's EM loop as one task through rt::EmCpuWindows.
  const auto ws = test_windows(Eigen::Vector3d(1, 1, 1));
  const Built b = build(ws);
  const std::vector<std::uint32_t> active = {0, 1, 2, 3, 4};
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = 2;
  rt::Runtime r(o);
  rt::EmStatistics batched, per_window;
  rt::em_step(r, b.batch, b.constants, active, batched);
  const rt::EmCpuWindows cpu(b.batch);
  cpu.prepare(per_window);
  r.threads().run([&] {
    for (const std::uint32_t w : {4u, 2u, 0u, 3u, 1u}) {
      std::vector<double> scratch(cpu.scratch_size(w));
      cpu.step(w, b.constants, per_window, scratch);
    }
  });
  EXPECT_EQ(per_window.component, batched.component);
  EXPECT_EQ(per_window.log_likelihood, batched.log_likelihood);
  // The chunks on the calling thread (em_fit while windows wait in its queue): the same.
  rt::EmStatistics serial;
  cpu.prepare(serial);
  r.threads().run([&] {
    for (const std::uint32_t w : {1u, 3u, 0u, 2u, 4u}) {
      std::vector<double> scratch(cpu.scratch_size(w));
      cpu.step(w, b.constants, serial, scratch, /*parallel_chunks=*/false);
    }
  });
  EXPECT_EQ(serial.component, batched.component);
  EXPECT_EQ(serial.log_likelihood, batched.log_likelihood);
  auto nan_constants = b.constants;
  nan_constants[3] = std::nanf("");
  std::vector<double> scratch(cpu.scratch_size(0));
  EXPECT_THROW(cpu.step(0, nan_constants, per_window, scratch), std::invalid_argument);
}

TEST(EmStepCpu, RejectsMalformedBatches) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  rt::Runtime r(o);
  const auto ws = test_windows(Eigen::Vector3d::Zero());
  Built b = build(ws);
  rt::EmStatistics st;
  const std::vector<std::uint32_t> active = {0};
  std::vector<float> short_constants(b.constants.begin(), b.constants.end() - 10);
  EXPECT_THROW(rt::em_step(r, b.batch, short_constants, active, st), std::invalid_argument);
  const std::vector<std::uint32_t> bad_active = {9};
  EXPECT_THROW(rt::em_step(r, b.batch, b.constants, bad_active, st), std::invalid_argument);
  const std::vector<std::uint32_t> twice = {1, 1};
  EXPECT_THROW(rt::em_step(r, b.batch, b.constants, twice, st), std::invalid_argument);
  auto nan_constants = b.constants;
  nan_constants[3] = std::nanf("");
  EXPECT_THROW(rt::em_step(r, b.batch, nan_constants, active, st), std::invalid_argument);
  b.batch.windows[0].point_count = 100000;
  EXPECT_THROW(rt::em_step(r, b.batch, b.constants, active, st), std::invalid_argument);
}

}  // namespace
}  // namespace gmmx
