// CSQMI (kernels/csqmi.h, runtime/csqmi.h): the banded, scaled float kernel against the term-by-term
// double closed form (tests/reference), both against exact Cauchy-Schwarz QMI by enumerating every
// occupancy configuration of short beams, and backend parity.
#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "kernels/csqmi.h"
#include "reference/planner_reference.h"
#include "runtime/csqmi.h"
#include "runtime/runtime.h"
#include "support/philox_words.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

// Float kernel vs double reference: float sums of O(n) terms each in [0, 1] (relative error ~1e-6 per
// operation over <= 500 cells) plus the 6-sigma band truncation (2e-8 relative).
constexpr double kFloatAbsTol = 2e-4;
constexpr double kFloatRelTol = 1e-3;
// Closed form vs enumeration, both double: Simpson with h <= s/40 over +-12 s (error ~1e-10).
constexpr double kEnumerationTol = 1e-7;
// Backends run the same float code; exp/log on the device may differ by a few ulp.
constexpr double kParityTol = 1e-4;

/// Philox uniform doubles in [0, 1) for a fixed seed.
struct Uniform : test::PhiloxWords {
  explicit Uniform(unsigned seed) : PhiloxWords(seed, 0x5eedu, 1) {}
};

/// A random occupancy: known free, known occupied, unknown (0.5) or anything in between, like a map.
double random_occupancy(Uniform& u) {
  const double c = u();
  if (c < 0.3) return 0.02 + 0.2 * u();
  if (c < 0.5) return 0.75 + 0.24 * u();
  if (c < 0.8) return 0.5;
  return u();
}

struct KernelParams {
  double delta = 0.2, sigma = 0.1, r_max = 5.0;
  int band() const { return static_cast<int>(std::ceil(6.0 * std::sqrt(2.0) * sigma / delta)); }
};

double kernel_beam(const std::vector<double>& o, const KernelParams& p) {
  const int band = p.band();
  std::vector<float> kern(static_cast<std::size_t>(band) + 1);
  for (int d = 0; d <= band; ++d)
    kern[static_cast<std::size_t>(d)] = static_cast<float>(std::exp(-(d * p.delta) * (d * p.delta) / (4 * p.sigma * p.sigma)));
  gmmx_csqmi_acc acc;
  gmmx_csqmi_init(&acc);
  for (double v : o) gmmx_csqmi_add(&acc, static_cast<float>(v), band, kern.data());
  return gmmx_csqmi_finish(&acc, band, static_cast<float>(p.delta), static_cast<float>(p.r_max),
                           static_cast<float>(1.0 / (4 * p.sigma * p.sigma)));
}

std::vector<double> ranges(std::size_t n, double delta) {
  std::vector<double> mu(n);
  for (std::size_t k = 0; k < n; ++k) mu[k] = (static_cast<double>(k) + 0.5) * delta;
  return mu;
}

TEST(CsqmiMath, BandedKernelMatchesClosedFormOnRandomBeams) {
  Uniform u(1);
  for (int trial = 0; trial < 300; ++trial) {
    KernelParams p;
    p.sigma = 0.04 + 0.2 * u();
    const std::size_t n = 1 + static_cast<std::size_t>(u() * 60);
    p.r_max = (static_cast<double>(n) + 0.5 * u()) * p.delta + 0.01;
    std::vector<double> o(n);
    for (auto& v : o) v = random_occupancy(u);
    const double ref = reference::csqmi_closed_form(o, ranges(n, p.delta), p.r_max, p.sigma);
    const double got = kernel_beam(o, p);
    EXPECT_NEAR(got, ref, kFloatAbsTol + kFloatRelTol * std::abs(ref)) << "trial " << trial << " n " << n;
  }
}

TEST(CsqmiMath, ClosedFormAndKernelMatchEnumeratedCauchySchwarzQmi) {
  Uniform u(2);
  for (int trial = 0; trial < 40; ++trial) {
    KernelParams p;
    p.sigma = 0.05 + 0.15 * u();
    const std::size_t n = 1 + static_cast<std::size_t>(u() * 10);  // n <= 10
    p.r_max = static_cast<double>(n) * p.delta + 0.1 * u();
    std::vector<double> o(n);
    for (auto& v : o) v = random_occupancy(u);
    const auto mu = ranges(n, p.delta);
    const double exact = reference::csqmi_enumerated(o, mu, p.r_max, p.sigma);
    EXPECT_NEAR(reference::csqmi_closed_form(o, mu, p.r_max, p.sigma), exact, kEnumerationTol) << "trial " << trial;
    EXPECT_NEAR(kernel_beam(o, p), exact, kFloatAbsTol + kFloatRelTol * std::abs(exact)) << "trial " << trial;
    EXPECT_GE(exact, -kEnumerationTol);  // Cauchy-Schwarz: I_CS >= 0
  }
}

TEST(CsqmiMath, CertainCellsCarryNoInformationAndUnknownOnesDo) {
  KernelParams p;
  EXPECT_NEAR(kernel_beam(std::vector<double>(25, 0.0), p), 0.0, 1e-6);
  EXPECT_NEAR(kernel_beam({0.0, 0.0, 1.0, 0.3, 0.7}, p), 0.0, 1e-6);  // wall at cell 3: the rest is hidden
  // Known free space leading into unknown space is worth more than the same free space ending at a
  // known wall (the view the planner should prefer), and that is worth more than all-known free.
  std::vector<double> into_unknown(25, 0.5), onto_wall(25, 0.5), all_free(25, 0.02);
  for (int k = 0; k < 10; ++k) into_unknown[static_cast<std::size_t>(k)] = onto_wall[static_cast<std::size_t>(k)] = 0.02;
  onto_wall[10] = 0.98;
  const double i_unknown = kernel_beam(into_unknown, p), i_wall = kernel_beam(onto_wall, p);
  EXPECT_GT(i_unknown, i_wall + 0.1);
  EXPECT_GT(i_wall, kernel_beam(std::vector<double>(25, 0.0), p));
  EXPECT_GT(i_unknown, kernel_beam(all_free, p));
}

TEST(CsqmiMath, LongBeamsDoNotUnderflow) {
  // 400 cells of high occupancy: the unscaled products (0.9^400 ~ 1e-18, squared 1e-37) would leave
  // float's normal range; the scaled kernel must still match the double reference.
  Uniform u(3);
  KernelParams p;
  p.delta = 0.05;
  const std::size_t n = 400;
  p.r_max = static_cast<double>(n) * p.delta;
  for (double level : {0.5, 0.7}) {
    std::vector<double> o(n);
    for (auto& v : o) v = level + 0.05 * u();
    const double ref = reference::csqmi_closed_form(o, ranges(n, p.delta), p.r_max, p.sigma);
    const double got = kernel_beam(o, p);
    ASSERT_TRUE(std::isfinite(got));
    EXPECT_NEAR(got, ref, kFloatAbsTol + kFloatRelTol * std::abs(ref)) << level;
  }
}

/// A random 3D grid: a mix of unknown, free and occupied cells.
struct RandomGrid {
  Eigen::Vector3i dims{24, 20, 12};
  Eigen::Vector3f origin{-2.4f, -2.0f, -1.2f};
  float res = 0.2f;
  std::vector<float> log_odds;
  std::vector<std::uint8_t> observed;
  explicit RandomGrid(unsigned seed) {
    Uniform u(seed);
    const std::size_t n = static_cast<std::size_t>(dims.prod());
    log_odds.resize(n);
    observed.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double p = random_occupancy(u);
      observed[i] = p == 0.5 ? 0 : 1;
      log_odds[i] = static_cast<float>(std::log(p / (1.0 - p)));
    }
  }
  rt::CsqmiGrid view() const { return {{origin, dims, res}, log_odds, observed}; }
  double probability(int x, int y, int z) const {
    const std::size_t i = static_cast<std::size_t>(x + dims.x() * (y + dims.y() * z));
    return observed[i] ? 1.0 / (1.0 + std::exp(-static_cast<double>(log_odds[i]))) : 0.5;
  }
};

class CsqmiBackend : public ::testing::TestWithParam<test::BackendCase> {};

TEST_P(CsqmiBackend, AxisBeamsMatchReferenceOnTheGrid) {
  // Beams along +-x from points on a cell's x boundary (centred in y and z), and along +-y from points
  // on a y boundary: every sample at (k + 1/2) delta lands on a cell centre, so the reference gathers
  // exactly the occupancies the kernel sees.
  const RandomGrid g(4);
  rt::Runtime runtime(GetParam().options);
  rt::CsqmiParams params;
  params.r_max_m = 1.9f;
  const int n_steps = rt::csqmi_steps(params, g.res);
  ASSERT_EQ(n_steps, 9);
  const int cells[3][3] = {{5, 5, 5}, {12, 10, 6}, {20, 3, 9}};
  for (int axis = 0; axis < 2; ++axis) {
    std::vector<float> endpoints;
    for (const auto& c : cells) {
      Eigen::Vector3f p = g.origin + g.res * (Eigen::Vector3f(float(c[0]), float(c[1]), float(c[2])) +
                                              Eigen::Vector3f::Constant(0.5f));
      p[axis] -= 0.5f * g.res;  // on the boundary between cell c - 1 and c along the beam axis
      endpoints.insert(endpoints.end(), {p.x(), p.y(), p.z(), 0.0f});
    }
    std::vector<float> beams(6, 0.0f);
    beams[static_cast<std::size_t>(axis)] = 1.0f;
    beams[static_cast<std::size_t>(3 + axis)] = -1.0f;
    std::vector<double> info(3);
    std::vector<float> per_beam;
    rt::csqmi(runtime, g.view(), params, endpoints, beams, info, &per_beam);
    for (int e = 0; e < 3; ++e) {
      double total = 0.0;
      for (int b = 0; b < 2; ++b) {
        std::vector<double> o;
        for (int k = 0; k < n_steps; ++k) {
          int c[3] = {cells[e][0], cells[e][1], cells[e][2]};
          c[axis] += b == 0 ? k : -k - 1;  // + direction: cells c, c+1, ...; - direction: c-1, c-2, ...
          if (c[axis] < 0 || c[axis] >= g.dims[axis]) break;
          o.push_back(g.probability(c[0], c[1], c[2]));
        }
        const double ref = reference::csqmi_closed_form(o, ranges(o.size(), g.res), params.r_max_m, params.noise_sigma_m);
        const float got = per_beam[static_cast<std::size_t>(e * 2 + b)];
        EXPECT_NEAR(got, ref, kFloatAbsTol + kFloatRelTol * std::abs(ref)) << "axis " << axis << " endpoint " << e << " beam " << b;
        total += static_cast<double>(got);
      }
      EXPECT_NEAR(info[static_cast<std::size_t>(e)], total, 1e-9);
    }
  }
}

TEST_P(CsqmiBackend, ParityWithCpuOnRandomEndpointsAndTheDefaultBeamSubset) {
  const RandomGrid g(5);
  const auto beams = rt::lidar_beam_subset(8, 60, 15.0f * 3.14159265f / 180.0f);
  Uniform u(6);
  std::vector<float> endpoints;
  for (int e = 0; e < 20; ++e) {
    const Eigen::Vector3f size = g.res * g.dims.cast<float>();
    endpoints.push_back(g.origin.x() + static_cast<float>(u()) * size.x());
    endpoints.push_back(g.origin.y() + static_cast<float>(u()) * size.y());
    endpoints.push_back(g.origin.z() + static_cast<float>(u()) * size.z());
    endpoints.push_back(static_cast<float>(6.28 * u() - 3.14));
  }
  rt::CsqmiParams params;
  params.r_max_m = 3.0f;
  rt::RuntimeOptions cpu_opts;
  cpu_opts.backend = rt::BackendChoice::Cpu;
  rt::Runtime cpu(cpu_opts);
  rt::Runtime runtime(GetParam().options);
  std::vector<double> ref(20), got(20);
  std::vector<float> ref_beams, got_beams;
  rt::csqmi(cpu, g.view(), params, endpoints, beams, ref, &ref_beams);
  rt::csqmi(runtime, g.view(), params, endpoints, beams, got, &got_beams);
  ASSERT_EQ(got_beams.size(), ref_beams.size());
  double max_diff = 0.0;
  for (std::size_t i = 0; i < got_beams.size(); ++i) max_diff = std::max(max_diff, double(std::abs(got_beams[i] - ref_beams[i])));
  EXPECT_LT(max_diff, kParityTol);
  for (int e = 0; e < 20; ++e) {
    EXPECT_NEAR(got[static_cast<std::size_t>(e)], ref[static_cast<std::size_t>(e)], kParityTol * 480);
    EXPECT_GT(ref[static_cast<std::size_t>(e)], 0.0);
  }
}

TEST_P(CsqmiBackend, SaturatedCellsCountAsCertainWhenAsked) {
  RandomGrid g(8);
  std::fill(g.observed.begin(), g.observed.end(), std::uint8_t{1});
  std::fill(g.log_odds.begin(), g.log_odds.end(), -2.0f);  // every cell at OctoMap's free clamp
  g.log_odds[static_cast<std::size_t>(15 + 24 * (10 + 20 * 6))] = 3.6f;  // one cell at the occupied clamp
  rt::Runtime runtime(GetParam().options);
  const auto beams = rt::lidar_beam_subset(4, 16, 0.26f);
  const std::vector<float> ep = {0.2f, 0.1f, 0.0f, 0.3f};
  std::vector<double> plain(1), certain(1);
  rt::CsqmiParams params;
  rt::csqmi(runtime, g.view(), params, ep, beams, plain);
  params.certain_free_log_odds = -1.95f;
  params.certain_occupied_log_odds = 3.45f;
  rt::csqmi(runtime, g.view(), params, ep, beams, certain);
  EXPECT_GT(plain[0], 10.0);         // p = 0.12 cells are uncertain to plain CSQMI
  EXPECT_NEAR(certain[0], 0.0, 1e-5);  // certain cells carry no information
  g.log_odds[static_cast<std::size_t>(13 + 24 * (10 + 20 * 6))] = -1.0f;  // a partly observed cell on a beam
  rt::csqmi(runtime, g.view(), params, ep, std::vector<float>{1, 0, 0}, certain);
  EXPECT_GT(certain[0], 1e-3);
  params.certain_free_log_odds = NAN;
  EXPECT_THROW(rt::csqmi(runtime, g.view(), params, ep, beams, plain), std::invalid_argument);
}

INSTANTIATE_TEST_SUITE_P(Backends, CsqmiBackend, ::testing::ValuesIn(test::backend_cases()), test::backend_case_name);

TEST(CsqmiValidation, RejectsMalformedInput) {
  const RandomGrid g(7);
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  rt::Runtime runtime(o);
  const std::vector<float> ep = {0, 0, 0, 0};
  const std::vector<float> beam = {1, 0, 0};
  std::vector<double> out(1);
  rt::CsqmiParams params;
  EXPECT_NO_THROW(rt::csqmi(runtime, g.view(), params, ep, beam, out));
  EXPECT_THROW(rt::csqmi(runtime, g.view(), params, std::vector<float>{0, 0, 0}, beam, out), std::invalid_argument);
  EXPECT_THROW(rt::csqmi(runtime, g.view(), params, std::vector<float>{0, NAN, 0, 0}, beam, out), std::invalid_argument);
  EXPECT_THROW(rt::csqmi(runtime, g.view(), params, ep, std::vector<float>{2, 0, 0}, out), std::invalid_argument);
  std::vector<double> wrong(2);
  EXPECT_THROW(rt::csqmi(runtime, g.view(), params, ep, beam, wrong), std::invalid_argument);
  auto bad = params;
  bad.noise_sigma_m = 0.0f;
  EXPECT_THROW(rt::csqmi(runtime, g.view(), bad, ep, beam, out), std::invalid_argument);
  bad = params;
  bad.noise_sigma_m = 10.0f;  // band beyond the kernel's ring
  EXPECT_THROW(rt::csqmi(runtime, g.view(), bad, ep, beam, out), std::invalid_argument);
  bad = params;
  bad.r_max_m = -1.0f;
  EXPECT_THROW(rt::csqmi(runtime, g.view(), bad, ep, beam, out), std::invalid_argument);
  rt::CsqmiGrid short_grid = g.view();
  short_grid.observed = short_grid.observed.subspan(1);
  EXPECT_THROW(rt::csqmi(runtime, short_grid, params, ep, beam, out), std::invalid_argument);
  // An endpoint outside the grid is valid: its beams gather nothing that is not in the grid.
  const std::vector<float> far = {100, 100, 100, 0};
  rt::csqmi(runtime, g.view(), params, far, beam, out);
  EXPECT_NEAR(out[0], 0.0, 1e-6);
}

}  // namespace
}  // namespace gmmx
