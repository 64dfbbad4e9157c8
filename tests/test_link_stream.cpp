// The receiving end of the link (pipeline/map/link_stream.h): framing a stream fed in arbitrary
// chunks, resynchronising after corrupt, truncated and garbage stretches with the right offsets and
// codes; the base station's map; and the link-rate queue (pipeline/map/link_rate.h) against
// schedules worked out by hand and against a slow time-stepped simulation of the same policy.
#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "pipeline/map/link_rate.h"
#include "pipeline/map/link_stream.h"

namespace gmmx::link {
namespace {

Keyframe small_keyframe(std::uint64_t id, int m) {
  Keyframe k;
  k.id = id;
  k.t = static_cast<double>(id);
  k.T_W_S.translation() = Eigen::Vector3d(static_cast<double>(id), 0.0, 1.0);
  for (int i = 0; i < m; ++i) {
    GaussianComponent c{};
    c.set_cov(Eigen::Vector3f(0.04f, 0.01f + 0.001f * static_cast<float>(i), 0.0004f).asDiagonal());
    c.set_mean(Eigen::Vector3f(static_cast<float>(id) + 0.3f * static_cast<float>(i), 1.0f, 0.5f));
    c.weight = 1.0f / static_cast<float>(m);
    k.occupied.components.push_back(c);
  }
  k.occupied.support = static_cast<std::uint64_t>(m) * 10;
  return k;
}

struct Stream {
  std::vector<std::uint8_t> bytes;
  std::vector<std::uint64_t> offsets;  ///< of each message
  std::vector<std::size_t> lengths;
};

Stream make_stream() {
  Stream s;
  OgChangeset c;
  c.sequence = 7;
  c.voxels = {{1, 2, 3, 0.5f}};
  RawScan r;
  r.points = Points::Constant(3, 4, 1.5f);
  const std::vector<std::vector<std::uint8_t>> messages = {encode_keyframe(small_keyframe(1, 5)), encode_keyframe_v2(small_keyframe(2, 9)),
                                                           encode_changeset(c), encode_raw_scan(r),
                                                           encode_keyframe_v2(small_keyframe(3, 4))};
  for (const auto& m : messages) {
    s.offsets.push_back(s.bytes.size());
    s.lengths.push_back(m.size());
    s.bytes.insert(s.bytes.end(), m.begin(), m.end());
  }
  return s;
}

/// Feeds `bytes` in random chunks, collecting every message.
std::vector<Received> read_all(StreamReader& reader, const std::vector<std::uint8_t>& bytes, std::mt19937& rng) {
  std::vector<Received> out;
  std::size_t pos = 0;
  while (pos < bytes.size()) {
    const std::size_t n = std::min(bytes.size() - pos, std::size_t{1} + rng() % 90);
    reader.feed({bytes.data() + pos, n});
    pos += n;
    while (auto r = reader.next()) out.push_back(std::move(*r));
  }
  reader.finish();
  while (auto r = reader.next()) out.push_back(std::move(*r));
  return out;
}

TEST(LinkStream, FramesMessagesFedInAnyChunks) {
  const Stream s = make_stream();
  std::mt19937 rng(1);
  for (int trial = 0; trial < 20; ++trial) {
    StreamReader reader;
    const auto got = read_all(reader, s.bytes, rng);
    ASSERT_EQ(got.size(), s.offsets.size());
    for (std::size_t i = 0; i < got.size(); ++i) {
      EXPECT_EQ(got[i].offset, s.offsets[i]);
      EXPECT_EQ(got[i].bytes.size(), s.lengths[i]);
    }
    EXPECT_EQ(got[1].header.version, kVersion2);
    EXPECT_EQ(std::get<Keyframe>(got[4].message).id, 3u);
    EXPECT_TRUE(reader.errors().empty());
    EXPECT_EQ(reader.bytes_fed(), s.bytes.size());
  }
}

TEST(LinkStream, ACorruptMessageIsSkippedWithItsOffsetAndCode) {
  const Stream s = make_stream();
  std::mt19937 rng(2);
  for (std::size_t bad = 0; bad < s.offsets.size(); ++bad) {
    auto bytes = s.bytes;
    bytes[s.offsets[bad] + s.lengths[bad] / 2] ^= 0x10;  // inside the payload: the CRC fails
    StreamReader reader;
    const auto got = read_all(reader, bytes, rng);
    ASSERT_EQ(got.size(), s.offsets.size() - 1) << bad;
    ASSERT_EQ(reader.errors().size(), 1u);
    const StreamError& e = reader.errors().front();
    EXPECT_EQ(e.offset, s.offsets[bad]);
    EXPECT_EQ(e.skipped, s.lengths[bad]);  // resumed at the next message's magic
    EXPECT_EQ(e.code, LinkError::Code::CrcMismatch);
    for (std::size_t i = 0, j = 0; i < s.offsets.size(); ++i) {
      if (i != bad) {
        EXPECT_EQ(got[j++].offset, s.offsets[i]);
      }
    }
  }
}

TEST(LinkStream, GarbageTruncationAndABadLengthAreSkipped) {
  const Stream s = make_stream();
  std::mt19937 rng(3);
  // Garbage before, between and after messages (bytes that cannot start a magic).
  std::vector<std::uint8_t> bytes;
  auto append = [&](std::size_t from, std::size_t to) {
    for (std::size_t i = from; i < to; ++i) bytes.push_back(s.bytes[i]);
  };
  bytes.resize(37, 0x11);
  const std::size_t first = bytes.size();
  append(0, s.offsets[2]);
  bytes.resize(bytes.size() + 100, 0xEE);
  append(s.offsets[2], s.bytes.size());
  append(0, 20);  // a message cut after 20 bytes
  StreamReader reader;
  const auto got = read_all(reader, bytes, rng);
  ASSERT_EQ(got.size(), s.offsets.size());
  EXPECT_EQ(got[0].offset, first);
  ASSERT_EQ(reader.errors().size(), 3u);
  EXPECT_EQ(reader.errors()[0].offset, 0u);
  EXPECT_EQ(reader.errors()[0].skipped, first);
  EXPECT_EQ(reader.errors()[0].code, LinkError::Code::BadMagic);
  EXPECT_EQ(reader.errors()[1].skipped, 100u);
  EXPECT_EQ(reader.errors()[2].code, LinkError::Code::Truncated);
  EXPECT_EQ(reader.errors()[2].offset, bytes.size() - 20);

  // A corrupted length field (CRC no longer checked until the bytes arrive): the reader waits, then
  // at the end of the stream reports it and finds the messages behind it.
  auto long_length = s.bytes;
  long_length[8 + 2] = 0x40;  // first message now declares about 4 MB
  StreamReader r2;
  const auto got2 = read_all(r2, long_length, rng);
  ASSERT_EQ(got2.size(), s.offsets.size() - 1);
  EXPECT_EQ(got2[0].offset, s.offsets[1]);
  ASSERT_EQ(r2.errors().size(), 1u);
  EXPECT_EQ(r2.errors()[0].code, LinkError::Code::Truncated);
}

TEST(LinkStream, BaseStationCountsAndIgnoresDuplicates) {
  const Stream s = make_stream();
  std::mt19937 rng(4);
  StreamReader reader;
  auto twice = s.bytes;
  twice.insert(twice.end(), s.bytes.begin(), s.bytes.begin() + static_cast<std::ptrdiff_t>(s.lengths[0]));
  BaseStation station;
  for (const auto& r : read_all(reader, twice, rng)) station.receive(r);
  EXPECT_EQ(station.map().size(), 3u);
  EXPECT_EQ(station.duplicate_keyframes(), 1u);
  EXPECT_EQ(station.newest_keyframe_t(), 3.0);
  const auto& v1 = station.counts().at({MessageKind::Keyframe, kVersion});
  EXPECT_EQ(v1.messages, 2u);
  EXPECT_EQ(v1.occupied_components, 10u);
  const auto& v2 = station.counts().at({MessageKind::Keyframe, kVersion2});
  EXPECT_EQ(v2.bytes, s.lengths[1] + s.lengths[4]);
  EXPECT_EQ(station.counts().at({MessageKind::RawScan, kVersion}).messages, 1u);
}

// ---------------------------------------------------------------------------------------------
// Link-rate model

std::vector<std::uint8_t> payload(std::size_t n) { return std::vector<std::uint8_t>(n, 0); }

TEST(LinkQueue, KeyframesFirstThenOldestAtTheRate) {
  LinkQueue q(800.0);  // 100 bytes per second
  q.push(MessageKind::Keyframe, 1, 0.0, payload(100));
  q.push(MessageKind::OgChangeset, 2, 0.5, payload(50));
  q.push(MessageKind::Keyframe, 3, 0.6, payload(100));
  EXPECT_TRUE(q.advance(0.99).empty());
  EXPECT_EQ(q.queued_bytes(), 250u);
  auto d = q.advance(1.0);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_DOUBLE_EQ(d[0].delivered_t, 1.0);
  // At t = 1 both wait; the keyframe (sent later) goes first.
  d = q.advance(10.0);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].id, 3u);
  EXPECT_DOUBLE_EQ(d[0].delivered_t, 2.0);
  EXPECT_EQ(d[1].id, 2u);
  EXPECT_DOUBLE_EQ(d[1].delivered_t, 2.5);
  EXPECT_EQ(q.queued_bytes(), 0u);
  // An idle link starts a message when it is sent.
  q.push(MessageKind::Keyframe, 4, 20.0, payload(10));
  d = q.advance(21.0);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_DOUBLE_EQ(d[0].delivered_t, 20.1);

  LinkQueue unlimited(0.0);
  unlimited.push(MessageKind::Keyframe, 1, 3.0, payload(1000));
  d = unlimited.advance(3.0);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].delivered_t, 3.0);
  EXPECT_THROW(LinkQueue(-1.0), std::invalid_argument);
  EXPECT_THROW(unlimited.push(MessageKind::Keyframe, 2, 1.0, payload(1)), std::invalid_argument);
}

/// The same policy simulated in steps of dt: at each step an idle link picks among the messages
/// sent by then (keyframe first, then oldest) and a busy one sends rate * dt bits.
std::vector<double> stepped_delivery(const std::vector<QueuedMessage>& sent, double rate_bps, double dt, double t_end) {
  std::vector<double> delivered(sent.size(), -1.0);
  std::vector<bool> done(sent.size(), false);
  int current = -1;
  double bits_left = 0.0;
  for (double t = 0.0; t <= t_end; t += dt) {
    if (current < 0) {
      for (std::size_t i = 0; i < sent.size(); ++i) {
        if (done[i] || sent[i].sent_t > t + 1e-12) continue;
        if (current < 0 || (sent[i].kind == MessageKind::Keyframe && sent[static_cast<std::size_t>(current)].kind != MessageKind::Keyframe))
          current = static_cast<int>(i);
      }
      if (current >= 0) bits_left = 8.0 * static_cast<double>(sent[static_cast<std::size_t>(current)].bytes.size());
    }
    if (current >= 0) {
      bits_left -= rate_bps * dt;
      if (bits_left <= 1e-9) {
        delivered[static_cast<std::size_t>(current)] = t + dt;
        done[static_cast<std::size_t>(current)] = true;
        current = -1;
      }
    }
  }
  return delivered;
}

TEST(LinkQueue, MatchesATimeSteppedSimulation) {
  std::mt19937 rng(5);
  const double rate = 500.0, dt = 1e-3;
  std::vector<QueuedMessage> sent;
  double t = 0.0;
  for (int i = 0; i < 60; ++i) {
    t += 0.1 * static_cast<double>(rng() % 40);
    const auto kind = rng() % 3 == 0 ? MessageKind::Keyframe : MessageKind::OgChangeset;
    sent.push_back({static_cast<std::uint64_t>(i), kind, static_cast<std::uint64_t>(i), t, 0.0, payload(10 + rng() % 200)});
  }
  LinkQueue q(rate);
  std::vector<double> delivered(sent.size(), -1.0);
  for (const auto& m : sent) {
    for (auto& d : q.advance(m.sent_t)) delivered[d.sequence] = d.delivered_t;
    q.push(m.kind, m.id, m.sent_t, m.bytes);
  }
  for (auto& d : q.advance(1e6)) delivered[d.sequence] = d.delivered_t;
  const auto reference = stepped_delivery(sent, rate, dt, t + 1000.0);
  for (std::size_t i = 0; i < sent.size(); ++i) {
    ASSERT_GE(reference[i], 0.0);
    // Each step of the reference can start a message up to dt late; 60 messages accumulate at most 60 dt.
    EXPECT_NEAR(delivered[i], reference[i], 61 * dt) << i;
    EXPECT_GE(delivered[i], sent[i].sent_t + 8.0 * static_cast<double>(sent[i].bytes.size()) / rate - 1e-9);
  }
}

}  // namespace
}  // namespace gmmx::link
