// The link format v1: round trips, CRC32C against a bitwise reference and the published check value,
// and a decoder that rejects every truncation and every corrupted byte with a LinkError.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

#include <gtest/gtest.h>

#include <Random123/philox.h>

#include "pipeline/map/link.h"
#include "support/test_support.h"

namespace gmmx::link {
namespace {

/// Pose comparison after the quaternion round trip: double rounding of R -> q -> R (~1e-16 per step).
constexpr double kPoseRoundTripTolerance = 1e-12;

/// Bitwise CRC32C (reflected polynomial 0x82F63B78), the definition, no tables or instructions.
std::uint32_t crc32c_bitwise(std::span<const std::uint8_t> bytes) {
  std::uint32_t crc = 0xFFFFFFFFu;
  for (std::uint8_t b : bytes) {
    crc ^= b;
    for (int k = 0; k < 8; ++k) crc = (crc & 1u) ? (crc >> 1) ^ 0x82F63B78u : (crc >> 1);
  }
  return ~crc;
}

GaussianComponent random_component(std::mt19937& rng) {
  std::uniform_real_distribution<float> u(-5.0f, 5.0f), s(0.01f, 0.5f), w(0.0f, 1.0f);
  Eigen::Matrix3f a = Eigen::Matrix3f::Random() * 0.3f;
  Eigen::Matrix3f c = a * a.transpose() + Eigen::Matrix3f::Identity() * s(rng) * s(rng);
  GaussianComponent g{};
  g.set_cov(c);
  g.set_mean({u(rng), u(rng), u(rng)});
  g.weight = w(rng);
  return g;
}

Pose random_pose(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  Eigen::Quaterniond q(u(rng), u(rng), u(rng), u(rng));
  q.normalize();
  Pose T = Pose::Identity();
  T.linear() = q.toRotationMatrix();
  T.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return T;
}

Keyframe random_keyframe(std::mt19937& rng, int mo, int mf) {
  Keyframe k;
  k.id = rng();
  k.t = 12.375 + rng() % 1000;
  k.T_W_S = random_pose(rng);
  for (int i = 0; i < mo; ++i) k.occupied.components.push_back(random_component(rng));
  for (int i = 0; i < mf; ++i) k.free.components.push_back(random_component(rng));
  k.occupied.support = 12345;
  k.free.support = 678;
  // Mixing weights sum to 1 (the decoders check it).
  for (Gmm* g : {&k.occupied, &k.free}) {
    double sum = 0.0;
    for (const auto& c : g->components) sum += static_cast<double>(c.weight);
    for (auto& c : g->components) c.weight = static_cast<float>(static_cast<double>(c.weight) / sum);
  }
  return k;
}

/// Largest elementwise difference of two poses (a plain loop: Eigen's isApprox on 4x4 doubles trips
/// a GCC 12 AVX-512 maybe-uninitialized false positive).
double pose_difference(const Pose& a, const Pose& b) {
  double d = 0.0;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) d = std::max(d, std::abs(a.matrix()(r, c) - b.matrix()(r, c)));
  return d;
}

bool same_component(const GaussianComponent& a, const GaussianComponent& b) {
  return std::memcmp(&a, &b, sizeof a) == 0;  // bit-exact: the format stores the float32 as is
}

TEST(LinkCrc, MatchesCheckValueAndBitwiseDefinition) {
  const std::string check = "123456789";
  const std::span<const std::uint8_t> cs(reinterpret_cast<const std::uint8_t*>(check.data()), check.size());
  EXPECT_EQ(crc32c(cs), 0xE3069283u);  // the CRC-32C check value (RFC 3720, B.4)
  std::mt19937 rng(7);
  for (std::size_t n = 0; n < 300; ++n) {
    std::vector<std::uint8_t> b(n);
    for (auto& x : b) x = static_cast<std::uint8_t>(rng());
    ASSERT_EQ(crc32c(b), crc32c_bitwise(b)) << "length " << n;
  }
}

TEST(Link, KeyframeRoundTripIsExact) {
  std::mt19937 rng(1);
  for (const auto& [mo, mf] : {std::pair{0, 0}, {1, 0}, {0, 1}, {100, 100}, {7, 33}}) {
    const Keyframe k = random_keyframe(rng, mo, mf);
    const auto bytes = encode_keyframe(k);
    ASSERT_EQ(bytes.size(), keyframe_message_bytes(std::size_t(mo), std::size_t(mf)));
    ASSERT_EQ(bytes.size(), 112u + 40u * std::size_t(mo + mf));
    const Header h = peek_header(bytes);
    EXPECT_EQ(h.kind, MessageKind::Keyframe);
    EXPECT_EQ(h.length, bytes.size());
    const Keyframe d = decode_keyframe(bytes);
    EXPECT_EQ(d.id, k.id);
    EXPECT_EQ(d.t, k.t);
    EXPECT_EQ(d.occupied.support, k.occupied.support);
    EXPECT_EQ(d.free.support, k.free.support);
    EXPECT_LE(pose_difference(d.T_W_S, k.T_W_S), kPoseRoundTripTolerance);
    ASSERT_EQ(d.occupied.size(), k.occupied.size());
    ASSERT_EQ(d.free.size(), k.free.size());
    for (std::size_t i = 0; i < k.occupied.size(); ++i) EXPECT_TRUE(same_component(d.occupied.components[i], k.occupied.components[i]));
    for (std::size_t i = 0; i < k.free.size(); ++i) EXPECT_TRUE(same_component(d.free.components[i], k.free.components[i]));
    // decode-any gives the same.
    const Message m = decode(bytes);
    ASSERT_TRUE(std::holds_alternative<Keyframe>(m));
    // Re-encoding reproduces every byte outside the pose (the pose goes R -> q -> R, exact to
    // rounding only) and the CRC.
    const auto again = encode(m);
    ASSERT_EQ(again.size(), bytes.size());
    EXPECT_TRUE(std::equal(bytes.begin(), bytes.begin() + 28, again.begin()));
    EXPECT_TRUE(std::equal(bytes.begin() + 84, bytes.end() - 4, again.begin() + 84));
  }
}

TEST(Link, KnownBytesOfHeader) {
  Keyframe k;
  const auto b = encode_keyframe(k);
  ASSERT_EQ(b.size(), 112u);
  const std::uint8_t expected[12] = {'G', 'M', 'X', 'L', 1, 0, 1, 0, 112, 0, 0, 0};
  for (int i = 0; i < 12; ++i) EXPECT_EQ(b[std::size_t(i)], expected[i]) << "byte " << i;
  // The identity pose: qw = 1.0 as a little-endian double at offset 12 + 8 + 8 + 24 = 52.
  const std::uint8_t one[8] = {0, 0, 0, 0, 0, 0, 0xF0, 0x3F};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(b[52 + std::size_t(i)], one[i]);
}

TEST(Link, ChangesetAndRawScanRoundTrip) {
  OgChangeset c;
  c.sequence = 42;
  c.t = 3.5;
  c.resolution_m = 0.2f;
  for (int i = 0; i < 50; ++i) c.voxels.push_back({0.1f * float(i), -0.3f, 2.0f, float(i % 7) - 3.0f});
  auto b = encode_changeset(c);
  EXPECT_EQ(b.size(), 40u + 16u * 50u);
  const auto d = decode_changeset(b);
  EXPECT_EQ(d.sequence, 42u);
  EXPECT_EQ(d.t, 3.5);
  EXPECT_EQ(d.resolution_m, 0.2f);
  ASSERT_EQ(d.voxels.size(), c.voxels.size());
  for (std::size_t i = 0; i < c.voxels.size(); ++i) {
    EXPECT_EQ(d.voxels[i].x, c.voxels[i].x);
    EXPECT_EQ(d.voxels[i].log_odds, c.voxels[i].log_odds);
  }
  std::mt19937 rng(3);
  RawScan s;
  s.sequence = 9;
  s.t = 1.0;
  s.T_W_S = random_pose(rng);
  s.points = Points::Random(3, 321) * 10.0f;
  b = encode_raw_scan(s);
  EXPECT_EQ(b.size(), 92u + 12u * 321u);
  const auto r = decode_raw_scan(b);
  EXPECT_EQ(r.points, s.points);
  EXPECT_LE(pose_difference(r.T_W_S, s.T_W_S), kPoseRoundTripTolerance);
  EXPECT_TRUE(std::holds_alternative<RawScan>(decode(b)));
  // A valid message of another kind is refused by a kind-specific decoder.
  try {
    (void)decode_keyframe(b);
    FAIL() << "decode_keyframe accepted a raw scan";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.code(), LinkError::Code::WrongKind);
  }
}

std::vector<std::vector<std::uint8_t>> sample_messages() {
  std::mt19937 rng(11);
  OgChangeset c;
  c.voxels = {{1, 2, 3, 0.85f}, {4, 5, 6, -0.4f}};
  RawScan s;
  s.points = Points::Random(3, 5);
  return {encode_keyframe(random_keyframe(rng, 3, 2)), encode_changeset(c), encode_raw_scan(s),
          encode_keyframe_v2(random_keyframe(rng, 12, 7))};
}

TEST(LinkDecoder, EveryTruncationIsACleanError) {
  for (const auto& msg : sample_messages()) {
    for (std::size_t n = 0; n < msg.size(); ++n) {
      // A fresh allocation of exactly n bytes, so ASan catches any read past the span.
      std::vector<std::uint8_t> cut(msg.begin(), msg.begin() + static_cast<std::ptrdiff_t>(n));
      try {
        (void)decode(cut);
        FAIL() << "decoded a message truncated to " << n << " of " << msg.size() << " bytes";
      } catch (const LinkError& e) {
        EXPECT_EQ(e.code(), LinkError::Code::Truncated) << n << ": " << e.what();
      }
    }
    // Trailing garbage after a whole message is a length mismatch for a one-message decoder.
    auto longer = msg;
    longer.push_back(0);
    EXPECT_THROW((void)decode(longer), LinkError);
  }
}

TEST(LinkDecoder, EverySingleBitFlipIsDetected) {
  for (const auto& msg : sample_messages()) {
    for (std::size_t i = 0; i < msg.size(); ++i) {
      for (int bit = 0; bit < 8; ++bit) {
        auto bad = msg;
        bad[i] ^= static_cast<std::uint8_t>(1u << bit);
        EXPECT_THROW((void)decode(bad), LinkError) << "byte " << i << " bit " << bit;
      }
    }
  }
}

TEST(LinkDecoder, RandomMultiByteCorruptionNeverCrashes) {
  // Philox-driven: k random bytes overwritten; CRC32C detects all bursts <= 32 bits and all but
  // ~2^-32 of the rest, so every case must throw.
  const auto msgs = sample_messages();
  r123::Philox4x32 gen;
  const r123::Philox4x32::key_type key = {{2026u, 3u}};
  for (std::uint32_t trial = 0; trial < 4000; ++trial) {
    const r123::Philox4x32::ctr_type ctr = {{trial, 0u, 0u, 0u}};
    const auto r = gen(ctr, key);
    auto bad = msgs[r[0] % msgs.size()];
    const int k = 1 + int(r[1] % 6);
    for (int j = 0; j < k; ++j) {
      const auto rr = gen({{trial, std::uint32_t(j + 1), 0u, 0u}}, key);
      const std::size_t pos = rr[0] % bad.size();
      const auto val = static_cast<std::uint8_t>(rr[1]);
      if (bad[pos] == val) bad[pos] ^= 0x5A;
      else bad[pos] = val;
    }
    EXPECT_THROW((void)decode(bad), LinkError) << "trial " << trial;
  }
}

/// Re-seals a tampered message with a correct CRC, to reach the content checks behind it.
void reseal(std::vector<std::uint8_t>& m) {
  const std::uint32_t crc = crc32c(std::span<const std::uint8_t>(m).first(m.size() - 4));
  for (int i = 0; i < 4; ++i) m[m.size() - 4 + std::size_t(i)] = static_cast<std::uint8_t>(crc >> (8 * i));
}

void put_f32(std::vector<std::uint8_t>& m, std::size_t off, float v) {
  std::uint32_t u;
  std::memcpy(&u, &v, 4);
  for (int i = 0; i < 4; ++i) m[off + std::size_t(i)] = static_cast<std::uint8_t>(u >> (8 * i));
}

LinkError::Code code_of(const std::vector<std::uint8_t>& m) {
  try {
    (void)decode(m);
  } catch (const LinkError& e) {
    return e.code();
  }
  ADD_FAILURE() << "accepted";
  return LinkError::Code::Truncated;
}

TEST(LinkDecoder, HeaderErrorsHaveTheirCodes) {
  std::mt19937 rng(5);
  const auto good = encode_keyframe(random_keyframe(rng, 2, 1));
  auto m = good;
  m[0] = 'X';
  EXPECT_EQ(code_of(m), LinkError::Code::BadMagic);
  m = good;
  m[4] = 3;
  EXPECT_EQ(code_of(m), LinkError::Code::UnknownVersion);
  m = good;
  m[6] = 9;
  EXPECT_EQ(code_of(m), LinkError::Code::UnknownKind);
  m = good;
  m[11] = 0x10;  // 256 MiB
  EXPECT_EQ(code_of(m), LinkError::Code::Oversized);
  m = good;
  m[8] = 3;  // shorter than the header + CRC
  m[9] = m[10] = m[11] = 0;
  EXPECT_EQ(code_of(m), LinkError::Code::LengthMismatch);
  m = good;
  m[100] ^= 1;
  EXPECT_EQ(code_of(m), LinkError::Code::CrcMismatch);
  // Component count inconsistent with the length, CRC valid: a length mismatch, never an overread.
  m = good;
  m[12 + 8 + 8 + 56 + 16] = 200;
  reseal(m);
  EXPECT_EQ(code_of(m), LinkError::Code::LengthMismatch);
}

TEST(LinkDecoder, InvalidComponentsAreRejectedEvenWithAValidCrc) {
  std::mt19937 rng(6);
  const auto good = encode_keyframe(random_keyframe(rng, 1, 0));
  const std::size_t first = 12 + 8 + 8 + 56 + 16 + 8;  // byte offset of the first component: 108
  struct Case {
    std::size_t float_index;
    float value;
    const char* what;
  };
  const Case cases[] = {
      {0, std::numeric_limits<float>::quiet_NaN(), "NaN covariance"},
      {6, std::numeric_limits<float>::infinity(), "Inf mean"},
      {9, -0.1f, "negative weight"},
      {9, 1.5f, "weight above 1"},
      {0, -1.0f, "negative variance"},
      {1, 100.0f, "indefinite covariance (|xy| > sqrt(xx yy))"},
  };
  for (const auto& c : cases) {
    auto m = good;
    put_f32(m, first + 4 * c.float_index, c.value);
    reseal(m);
    EXPECT_EQ(code_of(m), LinkError::Code::InvalidContent) << c.what;
  }
  // The encoder refuses the same content, so it never emits what the decoder rejects.
  Keyframe k = random_keyframe(rng, 1, 0);
  k.occupied.components[0].weight = -1.0f;
  EXPECT_THROW((void)encode_keyframe(k), LinkError);
  k = random_keyframe(rng, 1, 0);
  k.T_W_S.linear() *= 2.0;
  EXPECT_THROW((void)encode_keyframe(k), LinkError);
  k = random_keyframe(rng, 0, 0);
  k.t = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW((void)encode_keyframe(k), LinkError);
}

TEST(LinkMap, SaveLoadRoundTripAndCorruptFiles) {
  const std::string dir = test::temp_dir("link");
  std::mt19937 rng(8);
  std::vector<Keyframe> ks;
  for (int i = 0; i < 5; ++i) ks.push_back(random_keyframe(rng, 10 + i, 5));
  const std::string path = dir + "/map.gmmx";
  save_map(path, ks);
  const auto back = load_map(path);
  ASSERT_EQ(back.size(), ks.size());
  for (std::size_t i = 0; i < ks.size(); ++i) {
    EXPECT_EQ(back[i].id, ks[i].id);
    ASSERT_EQ(back[i].occupied.size(), ks[i].occupied.size());
    EXPECT_TRUE(same_component(back[i].occupied.components.back(), ks[i].occupied.components.back()));
  }
  // Truncated file: the error names the file.
  std::ifstream in(path, std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  {
    std::ofstream out(dir + "/cut.gmmx", std::ios::binary);
    out.write(bytes.data(), std::streamsize(bytes.size() - 10));
  }
  try {
    (void)load_map(dir + "/cut.gmmx");
    FAIL();
  } catch (const LinkError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.gmmx"), std::string::npos) << e.what();
    EXPECT_EQ(e.code(), LinkError::Code::Truncated);
  }
  // A non-keyframe message in a map file.
  {
    OgChangeset c;
    const auto m = encode_changeset(c);
    std::ofstream out(dir + "/mixed.gmmx", std::ios::binary);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    out.write(reinterpret_cast<const char*>(m.data()), std::streamsize(m.size()));
  }
  try {
    (void)load_map(dir + "/mixed.gmmx");
    FAIL();
  } catch (const LinkError& e) {
    EXPECT_EQ(e.code(), LinkError::Code::WrongKind);
  }
  EXPECT_THROW((void)load_map(dir + "/does-not-exist.gmmx"), std::runtime_error);
  save_map(dir + "/empty.gmmx", {});
  EXPECT_TRUE(load_map(dir + "/empty.gmmx").empty());
}

TEST(LinkLedger, CountsCumulativeAndPerSecond) {
  Ledger l;
  std::mt19937 rng(9);
  const auto kf = encode_keyframe(random_keyframe(rng, 100, 100));  // 8112 bytes
  l.record("gmm", kf, 0.5);
  l.record("gmm", kf, 0.9);
  l.record("gmm", kf, 2.0);
  l.record("og", MessageKind::OgChangeset, 1000, 1.2);
  EXPECT_EQ(l.total_bytes("gmm"), 3u * 8112u);
  EXPECT_EQ(l.total_bytes("gmm", MessageKind::Keyframe), 3u * 8112u);
  EXPECT_EQ(l.total_bytes("gmm", MessageKind::RawScan), 0u);
  EXPECT_EQ(l.total_bytes("og"), 1000u);
  EXPECT_EQ(l.total_bytes(), 3u * 8112u + 1000u);
  EXPECT_EQ(l.message_count("gmm"), 3u);
  EXPECT_EQ(l.bytes_per_second("gmm"), (std::vector<std::uint64_t>{2 * 8112, 0, 8112}));
  EXPECT_EQ(l.cumulative_bytes("gmm"), (std::vector<std::uint64_t>{2 * 8112, 2 * 8112, 3 * 8112}));
  EXPECT_EQ(l.bytes_per_second("og"), (std::vector<std::uint64_t>{0, 1000, 0}));
  EXPECT_EQ(l.bytes_per_second("none"), (std::vector<std::uint64_t>{0, 0, 0}));
  EXPECT_EQ(l.methods(), (std::vector<std::string>{"gmm", "og"}));
  std::ostringstream csv;
  l.write_csv(csv);
  EXPECT_NE(csv.str().find("2,gmm,8112,24336"), std::string::npos) << csv.str();
  EXPECT_THROW(l.record("gmm", MessageKind::Keyframe, 1, -1.0), std::invalid_argument);
  EXPECT_THROW(l.record("gmm", MessageKind::Keyframe, 1, std::nan("")), std::invalid_argument);
}

}  // namespace
}  // namespace gmmx::link
