// Link format v2 (pipeline/map/link.h, docs/map.md): the range coder against the ideal code length
// of its adaptive model, every field against the unquantised GMM within the bound its step gives
// (computed here with Eigen's Cholesky, not the codec's), canonical order, byte-identical
// re-encoding, validity of everything decoded, corrupt messages, v1 beside v2.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "pipeline/map/link.h"
#include "pipeline/map/link_novelty.h"
#include "pipeline/map/link_v2.h"
#include "pipeline/map/range_coder.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/synthetic_scan.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx::link {
namespace {

/// Float32 rounding of the decoded covariance moves ln C_ii and the ratios by about 1e-7 times the
/// condition number; the test components have condition numbers below 1e4, so 1 % of a step covers it.
constexpr double kFloatSlackSteps = 0.01;

// ---------------------------------------------------------------------------------------------
// Range coder

TEST(RangeCoder, DecodesWhatItCodedAndCostsTheAdaptiveModelsCodeLength) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    // Bits from a few sources of different skew, each with its own adaptive probability.
    const int n = 1 + static_cast<int>(rng() % 20000);
    std::vector<unsigned> bits(static_cast<std::size_t>(n)), source(static_cast<std::size_t>(n));
    const double p1[4] = {0.5, 0.1, 0.98, 0.003};
    for (int i = 0; i < n; ++i) {
      source[static_cast<std::size_t>(i)] = rng() % 4;
      bits[static_cast<std::size_t>(i)] = std::uniform_real_distribution<double>(0, 1)(rng) < p1[source[static_cast<std::size_t>(i)]];
    }
    std::vector<std::uint8_t> out;
    double ideal_bits = 0.0;
    {
      rc::Encoder e(out);
      rc::Prob p[4] = {rc::kProbInit, rc::kProbInit, rc::kProbInit, rc::kProbInit};
      for (int i = 0; i < n; ++i) {
        rc::Prob& q = p[source[static_cast<std::size_t>(i)]];
        const double p0 = q / 2048.0;
        ideal_bits -= std::log2(bits[static_cast<std::size_t>(i)] ? 1.0 - p0 : p0);
        e.bit(q, bits[static_cast<std::size_t>(i)]);
      }
      e.flush();
    }
    rc::Decoder d(out);
    rc::Prob p[4] = {rc::kProbInit, rc::kProbInit, rc::kProbInit, rc::kProbInit};
    for (int i = 0; i < n; ++i) ASSERT_EQ(d.bit(p[source[static_cast<std::size_t>(i)]]), bits[static_cast<std::size_t>(i)]) << i;
    EXPECT_EQ(d.overrun(), 0u);
    EXPECT_EQ(d.consumed(), out.size());  // the decoder reads exactly what the encoder wrote
    // The coder's overhead over the ideal code length: < 0.1 % plus the 4 flush bytes.
    EXPECT_LE(static_cast<double>(out.size()), ideal_bits / 8.0 * 1.001 + 5.0) << n;
    EXPECT_GE(static_cast<double>(out.size()), ideal_bits / 8.0 - 1.0) << n;
  }
}

TEST(RangeCoder, IntegersRoundTripIncludingExtremes) {
  std::mt19937_64 rng(4);
  std::vector<std::int64_t> values = {0, 1, -1, 2, -2, 63, 64, -65, (std::int64_t{1} << 38) - 1, -((std::int64_t{1} << 38) - 1)};
  for (int i = 0; i < 5000; ++i) {
    const int width = static_cast<int>(rng() % 38);
    values.push_back(static_cast<std::int64_t>(rng() % (std::uint64_t{1} << width)) * ((rng() & 1) ? 1 : -1));
  }
  std::vector<std::uint8_t> out;
  {
    rc::Encoder e(out);
    rc::IntModel s, u;
    for (auto v : values) {
      rc::put_int(e, s, v, true);
      rc::put_int(e, u, std::abs(v), false);
    }
    e.flush();
  }
  rc::Decoder d(out);
  rc::IntModel s, u;
  for (auto v : values) {
    std::int64_t a = 0, b = 0;
    ASSERT_TRUE(rc::get_int(d, s, true, a));
    ASSERT_TRUE(rc::get_int(d, u, false, b));
    ASSERT_EQ(a, v);
    ASSERT_EQ(b, std::abs(v));
  }
  EXPECT_EQ(d.overrun(), 0u);
}

// ---------------------------------------------------------------------------------------------
// Keyframes

/// A component like EM's: a disc or a needle or a blob of random orientation, condition number
/// below 1e4, mean on a 0.1 m lattice cell of its own (so the nearest decoded mean identifies it).
GaussianComponent shaped_component(std::mt19937& rng, const Eigen::Vector3d& mean) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Eigen::Matrix3d R = Eigen::Quaterniond(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized().toRotationMatrix();
  Eigen::Vector3d sd(0.02 + 0.5 * u(rng), 0.02 + 0.5 * u(rng), 0.005 + 0.3 * u(rng));
  const Eigen::Matrix3d cov = R * sd.cwiseProduct(sd).asDiagonal() * R.transpose();
  GaussianComponent g{};
  g.set_cov(cov.cast<float>());
  g.set_mean(mean.cast<float>());
  g.weight = static_cast<float>(0.01 + u(rng));
  return g;
}

Keyframe shaped_keyframe(std::mt19937& rng, int mo, int mf) {
  Keyframe k;
  k.id = rng() % 100000;
  k.t = 0.1 * static_cast<double>(rng() % 15000);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  k.T_W_S.linear() = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
  const Eigen::Vector3d origin(40.0 * u(rng), 40.0 * u(rng), 5.0 * u(rng));
  k.T_W_S.translation() = origin;
  std::vector<int> cells(1000);
  std::iota(cells.begin(), cells.end(), 0);
  std::shuffle(cells.begin(), cells.end(), rng);
  int next = 0;
  for (Gmm* g : {&k.occupied, &k.free}) {
    const int m = g == &k.occupied ? mo : mf;
    for (int i = 0; i < m; ++i) {
      const int c = cells[static_cast<std::size_t>(next++)];
      const Eigen::Vector3d cell(c % 10, (c / 10) % 10, c / 100);
      // Cells 0.5 m apart, the mean within 0.1 m of the cell centre.
      const Eigen::Vector3d mean = origin + 0.5 * (cell - Eigen::Vector3d::Constant(4.5)) +
                                   0.1 * Eigen::Vector3d(u(rng), u(rng), u(rng));
      g->components.push_back(shaped_component(rng, mean));
    }
    double sum = 0.0;
    for (const auto& c : g->components) sum += static_cast<double>(c.weight);
    for (auto& c : g->components) c.weight = static_cast<float>(static_cast<double>(c.weight) / sum);
    g->support = m == 0 ? 0 : 1000 + rng() % 100000;
  }
  return k;
}

struct Fields {
  Eigen::Vector3d log_sd;  ///< ln C_00, ln C_11, ln C_22
  Eigen::Vector3d ratio;   ///< C_10 / C'_11, C_20 / C'_22, C_21 / C'_22, C'_ii = max(C_ii, floor)
};

Fields fields_of(const GaussianComponent& c, double floor) {
  const Eigen::Matrix3d L = c.cov_mat().cast<double>().llt().matrixL();
  const double d11 = std::max(L(1, 1), floor), d22 = std::max(L(2, 2), floor);
  return {{std::log(L(0, 0)), std::log(L(1, 1)), std::log(L(2, 2))}, {L(1, 0) / d11, L(2, 0) / d22, L(2, 1) / d22}};
}

/// Checks every decoded component against the original it came from (the nearest mean) within the
/// bounds of `q`'s steps, and that the decoded mixture is a valid GMM.
void expect_within_quanta(const Gmm& original, const Gmm& decoded, const Quantisation& q) {
  ASSERT_EQ(decoded.size(), original.size());
  EXPECT_EQ(decoded.support, original.support);
  const double mean_step = static_cast<float>(q.mean_step_m), sd_step = static_cast<float>(q.log_sd_step),
               ratio_step = static_cast<float>(q.ratio_step), floor = static_cast<float>(q.ratio_floor_m);
  double weight_sum = 0.0, original_sum = 0.0;
  for (const auto& c : original.components) original_sum += static_cast<double>(c.weight);
  std::vector<bool> used(decoded.size(), false);
  for (const auto& o : original.components) {
    std::size_t best = 0;
    double best_d = 1e30;
    for (std::size_t j = 0; j < decoded.size(); ++j) {
      const double d = (decoded.components[j].mean_vec() - o.mean_vec()).cast<double>().norm();
      if (d < best_d) best_d = d, best = j;
    }
    ASSERT_FALSE(used[best]) << "two originals map to decoded component " << best;
    used[best] = true;
    const auto& c = decoded.components[best];
    for (int a = 0; a < 3; ++a) {
      const double ulp = std::abs(static_cast<double>(o.mean[a])) * 1.2e-7;  // float32 rounding of the decoded mean
      EXPECT_LE(std::abs(static_cast<double>(c.mean[a]) - static_cast<double>(o.mean[a])), mean_step / 2 + 2 * ulp) << "mean axis " << a;
    }
    const Fields fo = fields_of(o, floor), fc = fields_of(c, floor);
    for (int a = 0; a < 3; ++a) {
      EXPECT_LE(std::abs(fc.log_sd[a] - fo.log_sd[a]), sd_step * (0.5 + kFloatSlackSteps)) << "ln C_" << a << a;
      // Each in its own unit max(C_ii, floor): the decoded ratio is the code times the step.
      EXPECT_LE(std::abs(fc.ratio[a] - fo.ratio[a]), ratio_step * (0.5 + kFloatSlackSteps)) << "ratio " << a;
    }
    EXPECT_LE(std::abs(static_cast<double>(c.weight) - static_cast<double>(o.weight) / original_sum), std::ldexp(1.0, -q.weight_bits));
    EXPECT_GE(c.weight, 0.0f);
    EXPECT_LE(c.weight, 1.0f);
    const Eigen::Matrix3d S = c.cov_mat().cast<double>();
    EXPECT_EQ(S, S.transpose());
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(S).eigenvalues().minCoeff(), 0.0);
    weight_sum += static_cast<double>(c.weight);
  }
  if (!original.empty()) {
    EXPECT_NEAR(weight_sum, 1.0, 1e-6);
  }
}

TEST(LinkV2, EveryFieldWithinItsQuantumForSeveralSteps) {
  std::mt19937 rng(7);
  const Quantisation steps[] = {{},
                                {0.005, 0.01, 0.01, 16},
                                {0.1, 0.2, 0.2, 8},
                                {0.02, 0.05, 0.05, 12, 0.0},
                                {0.05, 0.2, 0.2, 8, 0.05},
                                {0.02, 0.05, 0.1, 10, 0.3}};
  for (const auto& q : steps) {
    for (int trial = 0; trial < 10; ++trial) {
      const Keyframe k = shaped_keyframe(rng, 1 + static_cast<int>(rng() % 150), static_cast<int>(rng() % 100));
      KeyframeCoding coding{q, q};
      coding.free.mean_step_m *= 2.0;  // the two mixtures carry their own steps
      const auto bytes = encode_keyframe_v2(k, coding);
      const Keyframe d = decode_keyframe(bytes);
      EXPECT_EQ(d.id, k.id);
      EXPECT_EQ(d.t, k.t);
      EXPECT_EQ(d.T_W_S.translation(), k.T_W_S.translation());  // f64
      EXPECT_LT((d.T_W_S.linear() - k.T_W_S.linear()).cwiseAbs().maxCoeff(), 1e-7);  // f32 rotation
      expect_within_quanta(k.occupied, d.occupied, coding.occupied);
      expect_within_quanta(k.free, d.free, coding.free);
      EXPECT_EQ(keyframe_coding(bytes).free.mean_step_m, static_cast<float>(coding.free.mean_step_m));
    }
  }
}

TEST(LinkV2, ReencodingADecodedMessageGivesTheSameBytes) {
  std::mt19937 rng(8);
  for (int trial = 0; trial < 30; ++trial) {
    const Keyframe k = shaped_keyframe(rng, static_cast<int>(rng() % 120), static_cast<int>(rng() % 120));
    const auto bytes = encode_keyframe_v2(k);
    EXPECT_EQ(encode_keyframe_v2(decode_keyframe(bytes)), bytes) << trial;
  }
}

TEST(LinkV2, OrderOfTheInputDoesNotMatter) {
  std::mt19937 rng(9);
  Keyframe k = shaped_keyframe(rng, 80, 40);
  const auto bytes = encode_keyframe_v2(k);
  std::shuffle(k.occupied.components.begin(), k.occupied.components.end(), rng);
  std::shuffle(k.free.components.begin(), k.free.components.end(), rng);
  EXPECT_EQ(encode_keyframe_v2(k), bytes);
}

TEST(LinkV2, RealFitIsSmallAndWithinQuanta) {
  rt::Runtime runtime(test::cpu_options(2));
  const Frame frame = mapping::synthetic_scan();
  const auto fit = mapping::fit_scan(runtime, frame, SensorModel{}, mapping::MappingConfig{});
  const Keyframe k = fit.keyframe(frame, 3);
  const auto v1 = encode_keyframe(k);
  const auto v2 = encode_keyframe_v2(k);
  const Keyframe d = decode_keyframe(v2);
  expect_within_quanta(k.occupied, d.occupied, KeyframeCoding{}.occupied);
  expect_within_quanta(k.free, d.free, KeyframeCoding{}.free);
  EXPECT_EQ(encode_keyframe_v2(d), v2);
  // At the default steps a component costs well under a sixth of v1's 40 bytes.
  const double per_component = static_cast<double>(v2.size()) / static_cast<double>(k.occupied.size() + k.free.size());
  EXPECT_LT(per_component, 6.5) << v2.size() << " bytes";
  std::printf("synthetic room: v1 %zu bytes, v2 %zu bytes (%.2f bytes a component)\n", v1.size(), v2.size(), per_component);
}

TEST(LinkV2, IllConditionedAndDegenerateContentEncodesToValidGmms) {
  // Condition numbers up to 1e8, equal components, zero weights, a single component, empty mixtures.
  std::mt19937 rng(10);
  Keyframe k = shaped_keyframe(rng, 0, 0);
  for (double cond : {1.0, 1e3, 1e5, 1e6, 1e7, 1e8}) {
    GaussianComponent c{};
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    const Eigen::Matrix3d S = R * Eigen::Vector3d(1.0, 1.0 / std::sqrt(cond), 1.0 / cond).asDiagonal() * R.transpose();
    c.set_cov(S.cast<float>());
    if (!link::detail::component_problem(c).empty()) continue;  // not SPD in float32 already: v1 refuses it too
    c.set_mean(Eigen::Vector3f(1.0f, 2.0f, 0.5f) + k.T_W_S.translation().cast<float>());
    c.weight = 0.0f;
    k.occupied.components.push_back(c);
    k.occupied.components.push_back(c);  // an exact duplicate
  }
  k.occupied.components.front().weight = 0.5f;
  k.occupied.components[1].weight = 0.5f;
  k.occupied.support = 50;
  k.free.components.push_back(shaped_component(rng, k.T_W_S.translation()));
  k.free.components.back().weight = 1.0f;
  k.free.support = 1;
  const auto bytes = encode_keyframe_v2(k);
  const Keyframe d = decode_keyframe(bytes);  // the decoder checks SPD, weights and canonical codes
  // The exact duplicates became one component each, with the sum of their weights.
  ASSERT_EQ(d.occupied.size(), k.occupied.size() / 2);
  // Re-encoding works; codes of condition numbers beyond float32's reach may move by a step.
  const Keyframe again = decode_keyframe(encode_keyframe_v2(d));
  EXPECT_EQ(again.occupied.size(), d.occupied.size());
  Keyframe empty = shaped_keyframe(rng, 0, 0);
  EXPECT_EQ(decode_keyframe(encode_keyframe_v2(empty)).occupied.size(), 0u);
}

TEST(LinkV2, RefusesWhatV1Refuses) {
  std::mt19937 rng(11);
  Keyframe k = shaped_keyframe(rng, 3, 2);
  k.occupied.components[1].cov[0] = -1.0f;
  EXPECT_THROW((void)encode_keyframe_v2(k), LinkError);
  k = shaped_keyframe(rng, 3, 2);
  k.free.components[0].weight = 0.9f;  // weights no longer sum to 1
  EXPECT_THROW((void)encode_keyframe_v2(k), LinkError);
  k = shaped_keyframe(rng, 3, 2);
  k.t = std::nan("");
  EXPECT_THROW((void)encode_keyframe_v2(k), LinkError);
  KeyframeCoding bad;
  bad.occupied.mean_step_m = 0.0;
  try {
    (void)encode_keyframe_v2(shaped_keyframe(rng, 3, 2), bad);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("mean_step_m"), std::string::npos) << e.what();
  }
  bad = {};
  bad.free.weight_bits = 30;
  EXPECT_THROW((void)encode_keyframe_v2(shaped_keyframe(rng, 3, 2), bad), std::invalid_argument);
  bad = {};
  bad.occupied.ratio_floor_m = -0.1;
  try {
    (void)encode_keyframe_v2(shaped_keyframe(rng, 3, 2), bad);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("ratio_floor_m"), std::string::npos) << e.what();
  }
}

/// Re-seals a tampered message with a correct length and CRC, to reach the content checks behind it.
void reseal(std::vector<std::uint8_t>& m) {
  const auto n = static_cast<std::uint32_t>(m.size());
  std::memcpy(m.data() + 8, &n, 4);
  const std::uint32_t crc = crc32c(std::span<const std::uint8_t>(m).first(m.size() - 4));
  std::memcpy(m.data() + m.size() - 4, &crc, 4);
}

TEST(LinkV2Decoder, ErrorsHaveTheirCodes) {
  std::mt19937 rng(12);
  const auto good = encode_keyframe_v2(shaped_keyframe(rng, 30, 20));
  auto code = [](const std::vector<std::uint8_t>& m) {
    try {
      (void)decode_keyframe(m);
    } catch (const LinkError& e) {
      return e.code();
    }
    ADD_FAILURE() << "accepted";
    return LinkError::Code::Truncated;
  };
  auto m = good;
  m[6] = 2;  // an OG changeset in version 2
  EXPECT_EQ(code(m), LinkError::Code::UnknownKind);
  m = good;
  m[50] ^= 4;
  EXPECT_EQ(code(m), LinkError::Code::CrcMismatch);
  m = std::vector<std::uint8_t>(good.begin(), good.end() - 1);
  EXPECT_EQ(code(m), LinkError::Code::Truncated);
  // The weight bits of the occupied mixture out of range, CRC valid.
  m = good;
  m[12 + 8 + 8 + 60 + 16] = 31;
  reseal(m);
  EXPECT_EQ(code(m), LinkError::Code::InvalidContent);
  // A step that is not finite.
  m = good;
  const float nan = std::nanf("");
  std::memcpy(m.data() + 12 + 8 + 8 + 60, &nan, 4);
  reseal(m);
  EXPECT_EQ(code(m), LinkError::Code::InvalidContent);
  // The component stream cut short (and re-sealed): the coder runs past its bytes.
  m = std::vector<std::uint8_t>(good.begin(), good.end() - 40);
  m.resize(m.size() + 4);
  reseal(m);
  const auto c = code(m);
  EXPECT_TRUE(c == LinkError::Code::InvalidContent || c == LinkError::Code::LengthMismatch) << to_string(c);
  // Bytes after the stream (re-sealed): a length mismatch.
  m = good;
  m.insert(m.end() - 4, 0x00);
  reseal(m);
  EXPECT_EQ(code(m), LinkError::Code::LengthMismatch);
}

/// The code a v2 keyframe message with bit `bit` of byte `i` flipped must be refused with: the
/// header's checks in their order (peek_header, then the declared length against the bytes), then
/// the CRC for everything behind the header.
LinkError::Code expected_flip_code(const std::vector<std::uint8_t>& good, std::size_t i, int bit) {
  if (i < 4) return LinkError::Code::BadMagic;
  if (i < 6) return LinkError::Code::UnknownVersion;  // 2 with one bit flipped is never 1 or 2
  if (i < 8) return LinkError::Code::UnknownKind;     // 0, 3, 5, ...: unknown, or not a keyframe in v2
  if (i < 12) {
    std::uint32_t length = 0;
    std::memcpy(&length, good.data() + 8, 4);
    length ^= std::uint32_t{1} << (8 * (i - 8) + static_cast<std::size_t>(bit));
    if (length > kMaxMessageBytes) return LinkError::Code::Oversized;
    if (length < kHeaderBytes + kCrcBytes) return LinkError::Code::LengthMismatch;
    return length > good.size() ? LinkError::Code::Truncated : LinkError::Code::LengthMismatch;
  }
  return LinkError::Code::CrcMismatch;
}

TEST(LinkV2Decoder, EveryTruncationAndEverySingleBitFlipIsRefusedWithItsCode) {
  rt::Runtime runtime(test::cpu_options(2));
  const Frame frame = mapping::synthetic_scan();
  const auto fit = mapping::fit_scan(runtime, frame, SensorModel{}, mapping::MappingConfig{});
  std::mt19937 rng(15);
  for (const auto& good : {encode_keyframe_v2(fit.keyframe(frame, 5)), encode_keyframe_v2(shaped_keyframe(rng, 9, 4))}) {
    for (std::size_t n = 0; n < good.size(); ++n) {
      const std::vector<std::uint8_t> cut(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(n));
      try {
        (void)decode_keyframe(cut);
        ADD_FAILURE() << "decoded a message cut to " << n << " of " << good.size() << " bytes";
      } catch (const LinkError& e) {
        EXPECT_EQ(e.code(), LinkError::Code::Truncated) << n << ": " << e.what();
      }
    }
    for (std::size_t i = 0; i < good.size(); ++i) {
      for (int bit = 0; bit < 8; ++bit) {
        auto bad = good;
        bad[i] ^= static_cast<std::uint8_t>(1u << bit);
        try {
          (void)decode_keyframe(bad);
          ADD_FAILURE() << "accepted a flip of byte " << i << " bit " << bit;
        } catch (const LinkError& e) {
          ASSERT_EQ(e.code(), expected_flip_code(good, i, bit)) << "byte " << i << " bit " << bit << ": " << e.what();
        }
      }
    }
  }
}

TEST(LinkV2Decoder, ResealedCorruptionIsRefusedOrDecodesToAValidCanonicalGmm) {
  std::mt19937 rng(13);
  const auto good = encode_keyframe_v2(shaped_keyframe(rng, 40, 20));
  int refused = 0, accepted = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    auto m = good;
    const int k = 1 + static_cast<int>(rng() % 4);
    for (int j = 0; j < k; ++j) m[12 + rng() % (m.size() - 16)] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
    reseal(m);
    try {
      const Keyframe d = decode_keyframe(m);
      ++accepted;
      // Whatever decodes is valid (the decoder checked) and is its own canonical coding.
      const auto again = encode_keyframe_v2(d, keyframe_coding(m));
      EXPECT_EQ(encode_keyframe_v2(decode_keyframe(again), keyframe_coding(again)), again);
    } catch (const LinkError& e) {
      ++refused;
      EXPECT_NE(e.code(), LinkError::Code::CrcMismatch);
    }
  }
  EXPECT_GT(refused, 2500);
  std::printf("re-sealed corruptions: %d refused, %d decoded\n", refused, accepted);
}

TEST(LinkV2, V1AndV2MessagesInOneMapFile) {
  std::mt19937 rng(14);
  const Keyframe a = shaped_keyframe(rng, 10, 5), b = shaped_keyframe(rng, 7, 3);
  const auto ma = encode_keyframe(a), mb = encode_keyframe_v2(b);
  const std::string dir = test::temp_dir("link_v2_map");
  const std::string path = dir + "/mixed.gmmx";
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::fwrite(ma.data(), 1, ma.size(), f);
    std::fwrite(mb.data(), 1, mb.size(), f);
    std::fclose(f);
  }
  const auto ks = load_map(path);
  ASSERT_EQ(ks.size(), 2u);
  // v1 stores the components as they are.
  ASSERT_EQ(ks[0].occupied.size(), a.occupied.size());
  EXPECT_EQ(std::memcmp(ks[0].occupied.components.data(), a.occupied.components.data(), a.occupied.size() * sizeof(GaussianComponent)), 0);
  EXPECT_EQ(encode_keyframe_v2(ks[1]), mb);
  EXPECT_EQ(peek_header(ma).version, kVersion);
  EXPECT_EQ(peek_header(mb).version, kVersion2);
  EXPECT_EQ(encode(Message{b}, kVersion2), mb);
  EXPECT_THROW((void)encode(Message{OgChangeset{}}, kVersion2), LinkError);
  EXPECT_THROW((void)encode(Message{b}, 7), std::invalid_argument);
}


// ---------------------------------------------------------------------------------------------
// Novelty filter

GaussianComponent gaussian(const Eigen::Vector3d& mean, const Eigen::Matrix3d& cov, float weight) {
  GaussianComponent g{};
  g.set_mean(mean.cast<float>());
  g.set_cov(cov.cast<float>());
  g.weight = weight;
  return g;
}

TEST(LinkNovelty, HellingerMatchesClosedFormAndMonteCarlo) {
  // Isotropic: H^2 = 1 - (2 s1 s2 / (s1^2 + s2^2))^(3/2) exp(-|d|^2 / (4 (s1^2 + s2^2))).
  for (double s1 : {0.05, 0.3}) {
    for (double s2 : {0.05, 0.2}) {
      for (double d : {0.0, 0.1, 0.5}) {
        const auto a = gaussian({0, 0, 0}, s1 * s1 * Eigen::Matrix3d::Identity(), 1.0f);
        const auto b = gaussian({d, 0, 0}, s2 * s2 * Eigen::Matrix3d::Identity(), 1.0f);
        const double h2 = 1.0 - std::pow(2 * s1 * s2 / (s1 * s1 + s2 * s2), 1.5) * std::exp(-d * d / (4 * (s1 * s1 + s2 * s2)));
        EXPECT_NEAR(hellinger(a, b), std::sqrt(h2), 1e-5) << s1 << " " << s2 << " " << d;
      }
    }
  }
  // Anisotropic: the Bhattacharyya coefficient E_p[sqrt(q(x) / p(x))] by Monte Carlo.
  std::mt19937 rng(21);
  const auto a = shaped_component(rng, {0.0, 0.0, 0.0}), b = shaped_component(rng, {0.05, -0.03, 0.02});
  const Eigen::Matrix3d Sa = a.cov_mat().cast<double>(), Sb = b.cov_mat().cast<double>();
  const Eigen::Matrix3d La = Sa.llt().matrixL();
  const Eigen::Vector3d mb = b.mean_vec().cast<double>();
  auto log_density = [](const Eigen::Vector3d& x, const Eigen::Vector3d& m, const Eigen::Matrix3d& S) {
    return -0.5 * (x - m).dot(S.llt().solve(x - m)) - 0.5 * std::log(S.determinant());
  };
  std::normal_distribution<double> n01;
  double sum = 0.0;
  const int samples = 200000;
  for (int i = 0; i < samples; ++i) {
    const Eigen::Vector3d x = La * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    sum += std::exp(0.5 * (log_density(x, mb, Sb) - log_density(x, Eigen::Vector3d::Zero(), Sa)));
  }
  EXPECT_NEAR(hellinger(a, b), std::sqrt(std::max(0.0, 1.0 - sum / samples)), 0.01);
}

TEST(LinkNovelty, DropsWhatWasSentAndKeepsEachKeptComponentsPoints) {
  std::mt19937 rng(22);
  const Keyframe first = shaped_keyframe(rng, 30, 10);
  Keyframe second = first;
  second.id = first.id + 1;
  second.T_W_S.translation() += Eigen::Vector3d(1.0, 0.0, 0.0);
  // The same surfaces seen again (1 mm off), and 5 new occupied components far from everything.
  for (auto& c : second.occupied.components) c.mean[0] += 0.001f;
  second.occupied.support = 5000;
  for (auto& c : second.occupied.components) c.weight *= 0.5f;
  for (int i = 0; i < 5; ++i) {
    auto c = shaped_component(rng, first.T_W_S.translation() + Eigen::Vector3d(20.0 + i, 0.0, 0.0));
    c.weight = 0.1f;
    second.occupied.components.push_back(c);
  }
  NoveltyFilter filter({0.1, 10.0});
  EXPECT_EQ(filter.filter(first).occupied.size(), first.occupied.size());  // nothing sent before
  const Keyframe sent = filter.filter(second);
  ASSERT_EQ(sent.occupied.size(), 5u);
  EXPECT_EQ(sent.free.size(), 0u);
  EXPECT_EQ(sent.free.support, 0u);
  EXPECT_EQ(sent.occupied.support, 2500u);  // each new component keeps 0.1 * 5000 points
  for (const auto& c : sent.occupied.components) EXPECT_NEAR(c.weight, 0.2f, 1e-6f);
  EXPECT_EQ(filter.dropped(), 30u + 10u);
  EXPECT_NO_THROW((void)encode_keyframe_v2(sent));  // a valid keyframe
  // Beyond the overlap radius nothing is compared; off, nothing is dropped.
  Keyframe far = second;
  far.T_W_S.translation() += Eigen::Vector3d(50.0, 0.0, 0.0);
  NoveltyFilter f2({0.1, 10.0});
  (void)f2.filter(first);
  EXPECT_EQ(f2.filter(far).occupied.size(), second.occupied.size());
  NoveltyFilter off;
  (void)off.filter(first);
  EXPECT_EQ(off.filter(second).occupied.size(), second.occupied.size());
  EXPECT_THROW(NoveltyFilter({1.5, 10.0}), std::invalid_argument);
}

}  // namespace
}  // namespace gmmx::link
