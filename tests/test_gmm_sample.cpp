// GMM sampling kernel: parity with the double-precision reference on every backend, statistics of
// the samples, determinism, and the support-proportional apportionment of counts.
#include <cmath>
#include <random>

#include <Random123/philox.h>
#include <gtest/gtest.h>

#include "pipeline/map/gmm_sampling.h"
#include "reference/gmm_sample_reference.h"
#include "kernels/gmm_sample.h"
#include "runtime/gmm_sample.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

/// |kernel - reference| per coordinate, relative to 1 + |x|: float storage of mu and L (2^-24) and
/// the few-ulp float log/cos/sin of the kernel against double, with margin.
constexpr double kParityRelTolerance = 1e-5;
/// Statistical bounds for n = 20000 samples: the mean within 5 standard errors per axis, each
/// covariance entry within 5 standard errors (sqrt((s_ii s_jj + s_ij^2) / n)).
constexpr double kStdErrors = 5.0;
/// The shared float log (relative) and sin/cos of a turn (absolute) against double libm: a few ulp.
constexpr double kPolyRelTolerance = 5e-7;
constexpr double kPolyAbsTolerance = 5e-7;

GaussianComponent random_component(std::mt19937& rng, float mean_scale) {
  std::uniform_real_distribution<float> u(-1.0f, 1.0f), s(0.01f, 0.3f);
  Eigen::Matrix3f a = Eigen::Matrix3f::Zero();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) a(i, j) = 0.4f * u(rng);
  const Eigen::Matrix3f c = a * a.transpose() + Eigen::Matrix3f::Identity() * s(rng) * s(rng);
  GaussianComponent g{};
  g.set_cov(c);
  g.set_mean(mean_scale * Eigen::Vector3f(u(rng), u(rng), u(rng)));
  g.weight = 0.5f * (1.0f + u(rng));
  return g;
}

class GmmSample : public ::testing::TestWithParam<test::BackendCase> {};

TEST_P(GmmSample, MatchesReference) {
  rt::Runtime runtime(GetParam().options);
  std::mt19937 rng(42);
  Gmm gmm;
  for (int m = 0; m < 37; ++m) gmm.components.push_back(random_component(rng, 50.0f));
  gmm.support = 5000;
  const std::uint64_t seed = 0x1234567890abcdefULL, stream = 77;
  const Points pts = sample_gmm(runtime, gmm, 5000, seed, stream);
  const auto counts = support_proportional_counts(gmm, 5000);
  ASSERT_EQ(pts.cols(), 5000);
  Eigen::Index col = 0;
  double worst = 0.0;
  for (std::size_t m = 0; m < gmm.size(); ++m) {
    const auto ref = reference::sample_component(gmm.components[m], seed, (stream << 32) | m, counts[m]);
    for (Eigen::Index j = 0; j < ref.cols(); ++j, ++col)
      for (int a = 0; a < 3; ++a)
        worst = std::max(worst, std::abs(double(pts(a, col)) - ref(a, j)) / (1.0 + std::abs(ref(a, j))));
  }
  EXPECT_EQ(col, pts.cols());
  EXPECT_LE(worst, kParityRelTolerance);
}

TEST_P(GmmSample, SampleStatisticsMatchTheComponent) {
  rt::Runtime runtime(GetParam().options);
  std::mt19937 rng(3);
  for (int trial = 0; trial < 3; ++trial) {
    Gmm gmm;
    gmm.components.push_back(random_component(rng, 5.0f));
    gmm.components[0].weight = 1.0f;
    const int n = 20000;
    const Points pts = sample_gmm(runtime, gmm, n, 1000 + std::uint64_t(trial));
    // Plain loops (a dynamic-size Eigen product trips a GCC 12 AVX-512 maybe-uninitialized warning).
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int i = 0; i < n; ++i) mean += pts.col(i).cast<double>();
    mean /= double(n);
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d d = pts.col(i).cast<double>() - mean;
      cov += d * d.transpose();
    }
    cov /= double(n - 1);
    const Eigen::Matrix3d sigma = gmm.components[0].cov_mat().cast<double>();
    const Eigen::Vector3d mu = gmm.components[0].mean_vec().cast<double>();
    for (int i = 0; i < 3; ++i) {
      EXPECT_LE(std::abs(mean(i) - mu(i)), kStdErrors * std::sqrt(sigma(i, i) / n)) << "axis " << i;
      for (int j = 0; j < 3; ++j) {
        const double se = std::sqrt((sigma(i, i) * sigma(j, j) + sigma(i, j) * sigma(i, j)) / n);
        EXPECT_LE(std::abs(cov(i, j) - sigma(i, j)), kStdErrors * se) << i << "," << j;
      }
    }
  }
}

TEST_P(GmmSample, ComponentSamplesDoNotDependOnTheRestOfTheBatch) {
  rt::Runtime runtime(GetParam().options);
  std::mt19937 rng(5);
  Gmm a, b;
  for (int m = 0; m < 4; ++m) a.components.push_back(random_component(rng, 3.0f));
  for (int m = 0; m < 3; ++m) b.components.push_back(random_component(rng, 3.0f));
  const std::vector<std::uint32_t> cb{10, 0, 25};
  const std::vector<std::vector<std::uint32_t>> both{{5, 6, 7, 8}, cb}, only_b{cb};
  const SampleSource sab[] = {{&a, 1}, {&b, 2}};
  const SampleSource sb[] = {{&b, 2}};
  const auto s1 = sample_gmms_with_counts(runtime, sab, both, 9);
  const auto s2 = sample_gmms_with_counts(runtime, sb, only_b, 9);
  ASSERT_EQ(s1.offsets, (std::vector<std::uint32_t>{0, 26, 61}));
  ASSERT_EQ(s2.points.cols(), 35);
  EXPECT_EQ(s1.points.rightCols(35), s2.points);  // bit-identical on one backend
  // Another seed gives other points.
  const auto s3 = sample_gmms_with_counts(runtime, sb, only_b, 10);
  EXPECT_NE(s3.points, s2.points);
}

TEST(GmmSamplePhilox, SharedPhiloxMatchesRandom123) {
  // kernels/gmm_sample.h writes Philox4x32-10 on scalars (so the CPU loop vectorises): it must give
  // Random123's words for every counter and key.
  r123::Philox4x32 philox;
  std::mt19937 rng(99);
  for (int i = 0; i < 2000; ++i) {
    const std::uint32_t c[4] = {std::uint32_t(rng()), std::uint32_t(rng()), std::uint32_t(rng()), std::uint32_t(i % 3 ? rng() : 0u)};
    const std::uint32_t k[2] = {std::uint32_t(rng()), std::uint32_t(rng())};
    const auto ref = philox(r123::Philox4x32::ctr_type{{c[0], c[1], c[2], c[3]}}, r123::Philox4x32::key_type{{k[0], k[1]}});
    gmmx_u32 r0 = c[0], r1 = c[1], r2 = c[2], r3 = c[3], k0 = k[0], k1 = k[1];
    GMMX_SAMPLE_PHILOX4X32_10(r0, r1, r2, r3, k0, k1);
    ASSERT_EQ(r0, ref[0]);
    ASSERT_EQ(r1, ref[1]);
    ASSERT_EQ(r2, ref[2]);
    ASSERT_EQ(r3, ref[3]);
  }
}

TEST(GmmSamplePhilox, LogAndTurnMatchLibm) {
  // The shared polynomials against double libm on every 24-bit uniform of a sparse sweep.
  double worst_log = 0.0, worst_trig = 0.0;
  for (std::uint32_t k = 0; k < (1u << 24); k += 997) {
    const std::uint32_t bits = (k << 8) | 0x5au;
    const float u = gmmx_sample_uniform(bits);
    worst_log = std::max(worst_log, std::abs(double(gmmx_sample_log(u)) - std::log(double(u))) / std::max(1e-30, std::abs(std::log(double(u)))));
    float c, s;
    gmmx_sample_cos_sin_turn(bits, &c, &s);
    const double a = 2.0 * 3.14159265358979323846 * double(u);
    worst_trig = std::max({worst_trig, std::abs(double(c) - std::cos(a)), std::abs(double(s) - std::sin(a))});
  }
  EXPECT_LE(worst_log, kPolyRelTolerance);
  EXPECT_LE(worst_trig, kPolyAbsTolerance);
}

TEST_P(GmmSample, BackendsAgreeWithTheCpu) {
  rt::Runtime runtime(GetParam().options);
  rt::Runtime cpu(rt::RuntimeOptions{rt::BackendChoice::Cpu});
  std::mt19937 rng(8);
  Gmm gmm;
  for (int m = 0; m < 200; ++m) gmm.components.push_back(random_component(rng, 20.0f));
  const Points p = sample_gmm(runtime, gmm, 30011, 5);
  const Points q = sample_gmm(cpu, gmm, 30011, 5);
  ASSERT_EQ(p.cols(), q.cols());
  double worst = 0.0;
  for (Eigen::Index i = 0; i < p.cols(); ++i)
    for (int a = 0; a < 3; ++a) worst = std::max(worst, double(std::abs(p(a, i) - q(a, i))) / (1.0 + std::abs(double(q(a, i)))));
  EXPECT_LE(worst, kParityRelTolerance);
}

TEST_P(GmmSample, RejectsBadInput) {
  rt::Runtime runtime(GetParam().options);
  Gmm gmm;
  GaussianComponent c{};
  c.cov[0] = 1.0f;
  c.cov[3] = -1.0f;  // not positive definite
  c.cov[5] = 1.0f;
  c.weight = 1.0f;
  gmm.components.push_back(c);
  EXPECT_THROW((void)sample_gmm(runtime, gmm, 10, 1), std::invalid_argument);
  std::vector<float> factors(9, 0.0f);
  std::vector<std::uint64_t> keys{1};
  std::vector<std::uint32_t> offsets{0, 5};
  std::vector<float> out(3 * 4);
  EXPECT_THROW(rt::gmm_sample(runtime, rt::SampleBatch{factors, keys, offsets, 1}, out), std::invalid_argument);
  offsets = {1, 5};
  out.resize(3 * 5);
  EXPECT_THROW(rt::gmm_sample(runtime, rt::SampleBatch{factors, keys, offsets, 1}, out), std::invalid_argument);
  factors[0] = std::nanf("");
  offsets = {0, 5};
  EXPECT_THROW(rt::gmm_sample(runtime, rt::SampleBatch{factors, keys, offsets, 1}, out), std::invalid_argument);
}

INSTANTIATE_TEST_SUITE_P(Backends, GmmSample, ::testing::ValuesIn(test::backend_cases()), test::backend_case_name);

TEST(Apportion, LargestRemainder) {
  const std::vector<double> m{0.5, 0.3, 0.2};
  EXPECT_EQ(apportion(m, 10), (std::vector<std::uint32_t>{5, 3, 2}));
  // Quotas 3.333.., 3.333.., 3.333..: one extra to the first (ties to the lower index).
  const std::vector<double> eq{1, 1, 1};
  EXPECT_EQ(apportion(eq, 10), (std::vector<std::uint32_t>{4, 3, 3}));
  // Quotas 0.6, 2.7, 6.7: floors 0, 2, 6; remainders .6, .7, .7 -> +1 to indices 1 and 2.
  const std::vector<double> r{0.06, 0.27, 0.67};
  EXPECT_EQ(apportion(r, 10), (std::vector<std::uint32_t>{0, 3, 7}));
  const std::vector<double> z{0.0, 2.0, 0.0};
  EXPECT_EQ(apportion(z, 7), (std::vector<std::uint32_t>{0, 7, 0}));
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int t = 0; t < 100; ++t) {
    std::vector<double> w(1 + rng() % 50);
    for (auto& x : w) x = u(rng);
    const std::size_t total = rng() % 100000;
    const auto c = apportion(w, total);
    std::size_t s = 0;
    double sum = 0;
    for (double x : w) sum += x;
    for (std::size_t i = 0; i < w.size(); ++i) {
      s += c[i];
      EXPECT_LE(std::abs(double(c[i]) - double(total) * w[i] / sum), 1.0);  // within one of the quota
    }
    EXPECT_EQ(s, total);
  }
  const std::vector<double> bad{1.0, -1.0};
  EXPECT_THROW((void)apportion(bad, 3), std::invalid_argument);
  const std::vector<double> zero{0.0};
  EXPECT_THROW((void)apportion(zero, 3), std::invalid_argument);
}

TEST(Apportion, SupportProportionalAcrossMixtures) {
  rt::Runtime runtime(rt::RuntimeOptions{rt::BackendChoice::Cpu});
  Gmm a, b;
  GaussianComponent c{};
  c.cov[0] = c.cov[3] = c.cov[5] = 0.01f;
  c.weight = 0.5f;
  a.components = {c, c};
  a.support = 3000;
  b.components = {c, c};
  b.support = 1000;
  const SampleSource src[] = {{&a, 0}, {&b, 1}};
  const auto set = sample_gmms(runtime, src, 0, 1);  // total = N_a + N_b
  EXPECT_EQ(set.offsets, (std::vector<std::uint32_t>{0, 3000, 4000}));
  const auto half = sample_gmms(runtime, src, 0, 1, 0.5);
  EXPECT_EQ(half.offsets, (std::vector<std::uint32_t>{0, 1500, 2000}));
}

}  // namespace
}  // namespace gmmx
