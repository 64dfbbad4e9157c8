// The link format v1 (see link.h for the byte layout).
#include "pipeline/map/link.h"
#include "pipeline/map/link_detail.h"
#include "pipeline/map/link_v2.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <ostream>
#include <sstream>

#include <Eigen/Geometry>

#include "pipeline/io/input_limits.h"
#include "pipeline/io/point_cloud_io.h"

#if defined(__SSE4_2__)
#include <nmmintrin.h>
#endif

namespace gmmx::link {
namespace {

static_assert(std::endian::native == std::endian::little || std::endian::native == std::endian::big,
              "mixed-endian hosts are not supported");

/// Largest |q| - 1 the decoder accepts: encoders write a normalised double quaternion (error ~1e-16).
constexpr double kQuaternionNormTolerance = 1e-6;
/// Largest deviation of R^T R from I (Frobenius) that the encoder still calls a rotation.
constexpr double kRotationOrthonormalityTolerance = 1e-6;


// ---------------------------------------------------------------------------------------------
// CRC32C

constexpr std::array<std::uint32_t, 256> make_crc_table() {
  std::array<std::uint32_t, 256> table{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (c >> 1) ^ 0x82F63B78u : (c >> 1);  // reflected 0x1EDC6F41
    table[i] = c;
  }
  return table;
}
constexpr auto kCrcTable = make_crc_table();

}  // namespace

namespace detail {

[[noreturn]] void fail(LinkError::Code code, const std::string& what) {
  throw LinkError(code, "link: " + std::string(to_string(code)) + ": " + what);
}

void write_header(Writer& w, MessageKind kind, std::size_t length, std::uint16_t version) {
  w.u32(kMagic);
  w.u16(version);
  w.u16(static_cast<std::uint16_t>(kind));
  w.u32(static_cast<std::uint32_t>(length));
}

std::vector<std::uint8_t> finish(Writer& w, std::size_t expected) {
  auto& b = w.bytes();
  const std::uint32_t crc = crc32c(b);
  w.u32(crc);
  if (expected != 0 && b.size() != expected)  // an internal invariant: the layout constants and the writer agree
    throw std::logic_error("link: encoder wrote " + std::to_string(b.size()) + " bytes, expected " + std::to_string(expected));
  return std::move(b);
}

void check_size(std::size_t bytes, const char* what) {
  if (bytes > kMaxMessageBytes)
    fail(LinkError::Code::Oversized, std::string(what) + " needs " + std::to_string(bytes) + " bytes, above the " +
                                         std::to_string(kMaxMessageBytes) + "-byte maximum");
}

// ---------------------------------------------------------------------------------------------
// Pose and component validation (shared by encoder and decoder, so every encoded message decodes).

void check_translation(const Eigen::Vector3d& t, const std::string& what) {
  for (int a = 0; a < 3; ++a)
    if (!io::is_coordinate(t[a]))
      fail(LinkError::Code::InvalidContent, what + " translation is beyond the input limit max_coordinate_m = " +
                                                io::short_number(io::input_limits().max_coordinate_m) + " m");
}

void write_pose(Writer& w, const Pose& T_W_S, const char* what) {
  const Eigen::Matrix3d R = T_W_S.linear();
  const Eigen::Vector3d t = T_W_S.translation();
  if (!R.allFinite() || !t.allFinite()) fail(LinkError::Code::InvalidContent, std::string(what) + " pose is not finite");
  check_translation(t, std::string(what) + " pose");
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > kRotationOrthonormalityTolerance || R.determinant() <= 0.0)
    fail(LinkError::Code::InvalidContent, std::string(what) + " pose is not a rigid transform");
  const Eigen::Quaterniond q = Eigen::Quaterniond(R).normalized();
  w.f64(t.x());
  w.f64(t.y());
  w.f64(t.z());
  w.f64(q.w());
  w.f64(q.x());
  w.f64(q.y());
  w.f64(q.z());
}

Pose read_pose(Reader& r) {
  Eigen::Vector3d t;
  t.x() = r.f64();
  t.y() = r.f64();
  t.z() = r.f64();
  const double qw = r.f64(), qx = r.f64(), qy = r.f64(), qz = r.f64();
  Eigen::Quaterniond q(qw, qx, qy, qz);
  if (!t.allFinite() || !q.coeffs().allFinite()) fail(LinkError::Code::InvalidContent, "pose is not finite");
  check_translation(t, "pose");
  if (std::abs(q.norm() - 1.0) > kQuaternionNormTolerance)
    fail(LinkError::Code::InvalidContent, "pose quaternion is not unit (|q| = " + std::to_string(q.norm()) + ")");
  q.normalize();
  Pose T = Pose::Identity();
  T.linear() = q.toRotationMatrix();
  T.translation() = t;
  return T;
}

std::string component_problem(const GaussianComponent& c) {
  for (float v : c.cov)
    if (!std::isfinite(v)) return "covariance is not finite";
  for (float v : c.mean)
    if (!std::isfinite(v)) return "mean is not finite";
  if (!std::isfinite(c.weight)) return "weight is not finite";
  if (c.weight < 0.0f || c.weight > 1.0f) return "weight " + std::to_string(c.weight) + " is outside [0, 1]";
  // Symmetric positive definite <=> Cholesky succeeds with positive pivots (in double).
  const double a = c.cov[0], b = c.cov[1], d = c.cov[2], e = c.cov[3], f = c.cov[4], g = c.cov[5];
  const double l00s = a;
  if (!(l00s > 0.0)) return "covariance is not positive definite";
  const double l00 = std::sqrt(l00s);
  const double l10 = b / l00, l20 = d / l00;
  const double l11s = e - l10 * l10;
  if (!(l11s > 0.0)) return "covariance is not positive definite";
  const double l11 = std::sqrt(l11s);
  const double l21 = (f - l20 * l10) / l11;
  const double l22s = g - l20 * l20 - l21 * l21;
  if (!(l22s > 0.0)) return "covariance is not positive definite";
  return {};
}

std::string gmm_problem(const Gmm& gmm) {
  if (auto p = io::gmm_counts_problem(gmm.support, gmm.components.size()); !p.empty()) return p;
  double sum = 0.0;
  for (const auto& c : gmm.components) sum += static_cast<double>(c.weight);
  if (!gmm.components.empty() && std::abs(sum - 1.0) > kWeightSumTolerance)
    return "weights sum to " + std::to_string(sum) + ", not 1";
  return {};
}

}  // namespace detail

using namespace detail;

namespace {

void write_components(Writer& w, const Gmm& gmm, const char* which) {
  if (auto p = gmm_problem(gmm); !p.empty()) fail(LinkError::Code::InvalidContent, std::string(which) + " GMM: " + p);
  for (std::size_t m = 0; m < gmm.components.size(); ++m) {
    const auto& c = gmm.components[m];
    if (auto p = component_problem(c); !p.empty())
      fail(LinkError::Code::InvalidContent, std::string(which) + " component " + std::to_string(m) + ": " + p);
    for (float v : c.cov) w.f32(v);
    for (float v : c.mean) w.f32(v);
    w.f32(c.weight);
  }
}

void read_components(Reader& r, std::uint32_t count, Gmm& gmm, const char* which) {
  if (auto p = io::gmm_counts_problem(gmm.support, count); !p.empty())
    fail(LinkError::Code::InvalidContent, std::string(which) + " GMM: " + p);
  gmm.components.resize(count);
  for (std::uint32_t m = 0; m < count; ++m) {
    auto& c = gmm.components[m];
    for (float& v : c.cov) v = r.f32();
    for (float& v : c.mean) v = r.f32();
    c.weight = r.f32();
    if (auto p = component_problem(c); !p.empty())
      fail(LinkError::Code::InvalidContent, std::string(which) + " component " + std::to_string(m) + ": " + p);
  }
  if (auto p = gmm_problem(gmm); !p.empty()) fail(LinkError::Code::InvalidContent, std::string(which) + " GMM: " + p);
}

}  // namespace

Reader detail::open_message(std::span<const std::uint8_t> bytes, Header& header) {
  header = peek_header(bytes);
  if (bytes.size() < header.length)
    fail(LinkError::Code::Truncated, "message declares " + std::to_string(header.length) + " bytes, only " +
                                         std::to_string(bytes.size()) + " present");
  if (bytes.size() > header.length)
    fail(LinkError::Code::LengthMismatch, "message declares " + std::to_string(header.length) + " bytes, but " +
                                              std::to_string(bytes.size()) + " were given");
  const std::size_t body = header.length - kCrcBytes;
  std::uint32_t stored = 0;
  for (std::size_t i = 0; i < 4; ++i) stored |= static_cast<std::uint32_t>(bytes[body + i]) << (8 * i);
  const std::uint32_t actual = crc32c(bytes.first(body));
  if (stored != actual) {
    std::ostringstream os;
    os << "CRC32C " << std::hex << actual << " does not match the stored " << stored;
    fail(LinkError::Code::CrcMismatch, os.str());
  }
  return Reader(bytes.first(body), kHeaderBytes);
}

namespace {
void expect_kind(const Header& h, MessageKind want) {
  if (h.kind != want)
    fail(LinkError::Code::WrongKind, "expected a " + std::string(to_string(want)) + " message, got a " +
                                         std::string(to_string(h.kind)) + " message");
}

void expect_length(const Header& h, std::size_t expected, const char* what) {
  if (h.length != expected)
    fail(LinkError::Code::LengthMismatch, std::string(what) + " counts need " + std::to_string(expected) +
                                              " bytes, the header declares " + std::to_string(h.length));
}

Keyframe decode_keyframe_body(Reader& r, const Header& h) {
  if (h.length < kKeyframeFixedBytes) fail(LinkError::Code::LengthMismatch, "keyframe message shorter than its fixed part");
  Keyframe k;
  k.id = r.u64();
  k.t = r.f64();
  if (!std::isfinite(k.t)) fail(LinkError::Code::InvalidContent, "keyframe time is not finite");
  k.T_W_S = read_pose(r);
  k.occupied.support = r.u64();
  k.free.support = r.u64();
  const std::uint32_t mo = r.u32(), mf = r.u32();
  expect_length(h, kKeyframeFixedBytes + kComponentBytes * (std::size_t{mo} + std::size_t{mf}), "keyframe component");
  read_components(r, mo, k.occupied, "occupied");
  read_components(r, mf, k.free, "free");
  return k;
}

OgChangeset decode_changeset_body(Reader& r, const Header& h) {
  if (h.length < kChangesetFixedBytes) fail(LinkError::Code::LengthMismatch, "changeset message shorter than its fixed part");
  OgChangeset c;
  c.sequence = r.u64();
  c.t = r.f64();
  c.resolution_m = r.f32();
  if (!std::isfinite(c.t)) fail(LinkError::Code::InvalidContent, "changeset time is not finite");
  if (!std::isfinite(c.resolution_m) || !(c.resolution_m > 0.0f))
    fail(LinkError::Code::InvalidContent, "changeset resolution is not a positive finite number");
  const std::uint32_t v = r.u32();
  expect_length(h, kChangesetFixedBytes + kVoxelBytes * std::size_t{v}, "changeset voxel");
  c.voxels.resize(v);
  for (std::uint32_t i = 0; i < v; ++i) {
    auto& x = c.voxels[i];
    x.x = r.f32();
    x.y = r.f32();
    x.z = r.f32();
    x.log_odds = r.f32();
    if (!std::isfinite(x.x) || !std::isfinite(x.y) || !std::isfinite(x.z) || !std::isfinite(x.log_odds))
      fail(LinkError::Code::InvalidContent, "changeset voxel " + std::to_string(i) + " is not finite");
  }
  return c;
}

RawScan decode_raw_scan_body(Reader& r, const Header& h) {
  if (h.length < kRawScanFixedBytes) fail(LinkError::Code::LengthMismatch, "raw scan message shorter than its fixed part");
  RawScan s;
  s.sequence = r.u64();
  s.t = r.f64();
  if (!std::isfinite(s.t)) fail(LinkError::Code::InvalidContent, "raw scan time is not finite");
  s.T_W_S = read_pose(r);
  const std::uint32_t p = r.u32();
  expect_length(h, kRawScanFixedBytes + kPointBytes * std::size_t{p}, "raw scan point");
  s.points.resize(3, p);
  for (std::uint32_t i = 0; i < p; ++i) {
    for (int a = 0; a < 3; ++a) {
      const float v = r.f32();
      if (!std::isfinite(v)) fail(LinkError::Code::InvalidContent, "raw scan point " + std::to_string(i) + " is not finite");
      s.points(a, i) = v;
    }
  }
  return s;
}

}  // namespace

std::string_view to_string(MessageKind kind) {
  switch (kind) {
    case MessageKind::Keyframe: return "keyframe";
    case MessageKind::OgChangeset: return "og-changeset";
    case MessageKind::RawScan: return "raw-scan";
  }
  return "unknown";
}

std::string_view to_string(LinkError::Code code) {
  switch (code) {
    case LinkError::Code::Truncated: return "truncated";
    case LinkError::Code::BadMagic: return "bad magic";
    case LinkError::Code::UnknownVersion: return "unknown version";
    case LinkError::Code::UnknownKind: return "unknown kind";
    case LinkError::Code::Oversized: return "oversized";
    case LinkError::Code::LengthMismatch: return "length mismatch";
    case LinkError::Code::CrcMismatch: return "CRC mismatch";
    case LinkError::Code::InvalidContent: return "invalid content";
    case LinkError::Code::WrongKind: return "wrong kind";
  }
  return "unknown error";
}

std::uint32_t crc32c(std::span<const std::uint8_t> bytes) {
  std::uint32_t crc = 0xFFFFFFFFu;
  std::size_t i = 0;
#if defined(__SSE4_2__) && defined(__x86_64__)
  std::uint64_t c64 = crc;
  for (; i + 8 <= bytes.size(); i += 8) {
    std::uint64_t word;
    std::memcpy(&word, bytes.data() + i, 8);  // little-endian host (x86-64)
    c64 = _mm_crc32_u64(c64, word);
  }
  crc = static_cast<std::uint32_t>(c64);
  for (; i < bytes.size(); ++i) crc = _mm_crc32_u8(crc, bytes[i]);
#else
  for (; i < bytes.size(); ++i) crc = kCrcTable[(crc ^ bytes[i]) & 0xFFu] ^ (crc >> 8);
#endif
  (void)kCrcTable;
  return crc ^ 0xFFFFFFFFu;
}

Header peek_header(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < kHeaderBytes)
    fail(LinkError::Code::Truncated, "need " + std::to_string(kHeaderBytes) + " header bytes, got " + std::to_string(bytes.size()));
  Reader r(bytes.first(kHeaderBytes), 0);
  const std::uint32_t magic = r.u32();
  if (magic != kMagic) {
    std::ostringstream os;
    os << "magic 0x" << std::hex << magic << " is not \"GMXL\" (0x" << kMagic << ")";
    fail(LinkError::Code::BadMagic, os.str());
  }
  Header h;
  h.version = r.u16();
  if (h.version != kVersion && h.version != kVersion2)
    fail(LinkError::Code::UnknownVersion, "version " + std::to_string(h.version) + " (this decoder reads versions " +
                                              std::to_string(kVersion) + " and " + std::to_string(kVersion2) + ")");
  const std::uint16_t kind = r.u16();
  if (kind < 1 || kind > 3) fail(LinkError::Code::UnknownKind, "kind " + std::to_string(kind));
  if (h.version == kVersion2 && kind != static_cast<std::uint16_t>(MessageKind::Keyframe))
    fail(LinkError::Code::UnknownKind, "kind " + std::to_string(kind) + " in version 2 (which has keyframes only)");
  h.kind = static_cast<MessageKind>(kind);
  h.length = r.u32();
  if (h.length > kMaxMessageBytes)
    fail(LinkError::Code::Oversized, "declared length " + std::to_string(h.length) + " exceeds the " +
                                         std::to_string(kMaxMessageBytes) + "-byte maximum");
  if (h.length < kHeaderBytes + kCrcBytes)
    fail(LinkError::Code::LengthMismatch, "declared length " + std::to_string(h.length) + " is below the header and CRC");
  return h;
}

std::size_t keyframe_message_bytes(std::size_t mo, std::size_t mf) { return kKeyframeFixedBytes + kComponentBytes * (mo + mf); }
std::size_t changeset_message_bytes(std::size_t voxels) { return kChangesetFixedBytes + kVoxelBytes * voxels; }
std::size_t raw_scan_message_bytes(std::size_t points) { return kRawScanFixedBytes + kPointBytes * points; }

std::vector<std::uint8_t> encode_keyframe(const Keyframe& k) {
  const std::size_t mo = k.occupied.components.size(), mf = k.free.components.size();
  if (mo > kMaxMessageBytes || mf > kMaxMessageBytes) check_size(kMaxMessageBytes + 1, "keyframe");
  const std::size_t n = keyframe_message_bytes(mo, mf);
  check_size(n, "keyframe");
  if (!std::isfinite(k.t)) fail(LinkError::Code::InvalidContent, "keyframe time is not finite");
  Writer w(n);
  write_header(w, MessageKind::Keyframe, n, kVersion);
  w.u64(k.id);
  w.f64(k.t);
  write_pose(w, k.T_W_S, "keyframe");
  w.u64(k.occupied.support);
  w.u64(k.free.support);
  w.u32(static_cast<std::uint32_t>(mo));
  w.u32(static_cast<std::uint32_t>(mf));
  write_components(w, k.occupied, "occupied");
  write_components(w, k.free, "free");
  return finish(w, n);
}

std::vector<std::uint8_t> encode_changeset(const OgChangeset& c) {
  if (c.voxels.size() > kMaxMessageBytes) check_size(kMaxMessageBytes + 1, "changeset");
  const std::size_t n = changeset_message_bytes(c.voxels.size());
  check_size(n, "changeset");
  if (!std::isfinite(c.t)) fail(LinkError::Code::InvalidContent, "changeset time is not finite");
  if (!std::isfinite(c.resolution_m) || !(c.resolution_m > 0.0f))
    fail(LinkError::Code::InvalidContent, "changeset resolution is not a positive finite number");
  Writer w(n);
  write_header(w, MessageKind::OgChangeset, n, kVersion);
  w.u64(c.sequence);
  w.f64(c.t);
  w.f32(c.resolution_m);
  w.u32(static_cast<std::uint32_t>(c.voxels.size()));
  for (std::size_t i = 0; i < c.voxels.size(); ++i) {
    const auto& v = c.voxels[i];
    if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z) || !std::isfinite(v.log_odds))
      fail(LinkError::Code::InvalidContent, "changeset voxel " + std::to_string(i) + " is not finite");
    w.f32(v.x);
    w.f32(v.y);
    w.f32(v.z);
    w.f32(v.log_odds);
  }
  return finish(w, n);
}

std::vector<std::uint8_t> encode_raw_scan(const RawScan& s) {
  const auto p = static_cast<std::size_t>(s.points.cols());
  if (p > kMaxMessageBytes) check_size(kMaxMessageBytes + 1, "raw scan");
  const std::size_t n = raw_scan_message_bytes(p);
  check_size(n, "raw scan");
  if (!std::isfinite(s.t)) fail(LinkError::Code::InvalidContent, "raw scan time is not finite");
  if (!s.points.allFinite()) fail(LinkError::Code::InvalidContent, "raw scan has non-finite points");
  Writer w(n);
  write_header(w, MessageKind::RawScan, n, kVersion);
  w.u64(s.sequence);
  w.f64(s.t);
  write_pose(w, s.T_W_S, "raw scan");
  w.u32(static_cast<std::uint32_t>(p));
  for (std::size_t i = 0; i < p; ++i)
    for (int a = 0; a < 3; ++a) w.f32(s.points(a, static_cast<Eigen::Index>(i)));
  return finish(w, n);
}

std::vector<std::uint8_t> encode(const Message& message) {
  return std::visit(
      [](const auto& m) -> std::vector<std::uint8_t> {
        using T = std::decay_t<decltype(m)>;
        if constexpr (std::is_same_v<T, Keyframe>) return encode_keyframe(m);
        else if constexpr (std::is_same_v<T, OgChangeset>) return encode_changeset(m);
        else return encode_raw_scan(m);
      },
      message);
}

std::vector<std::uint8_t> encode(const Message& message, std::uint16_t version) {
  if (version == kVersion) return encode(message);
  if (version != kVersion2) throw std::invalid_argument("link: no format version " + std::to_string(version));
  if (const auto* k = std::get_if<Keyframe>(&message)) return encode_keyframe_v2(*k);
  fail(LinkError::Code::UnknownKind, "version 2 has keyframes only");
}

Keyframe decode_keyframe(std::span<const std::uint8_t> bytes) {
  Header h;
  Reader r = open_message(bytes, h);
  expect_kind(h, MessageKind::Keyframe);
  if (h.version == kVersion2) return decode_keyframe_v2_body(r, bytes.first(h.length - kCrcBytes), nullptr);
  return decode_keyframe_body(r, h);
}

KeyframeCoding keyframe_coding(std::span<const std::uint8_t> bytes) {
  Header h;
  Reader r = open_message(bytes, h);
  expect_kind(h, MessageKind::Keyframe);
  if (h.version != kVersion2) fail(LinkError::Code::UnknownVersion, "a version 1 keyframe carries no quantisation");
  KeyframeCoding coding;
  (void)decode_keyframe_v2_body(r, bytes.first(h.length - kCrcBytes), &coding);
  return coding;
}

OgChangeset decode_changeset(std::span<const std::uint8_t> bytes) {
  Header h;
  Reader r = open_message(bytes, h);
  expect_kind(h, MessageKind::OgChangeset);
  return decode_changeset_body(r, h);
}

RawScan decode_raw_scan(std::span<const std::uint8_t> bytes) {
  Header h;
  Reader r = open_message(bytes, h);
  expect_kind(h, MessageKind::RawScan);
  return decode_raw_scan_body(r, h);
}

Message decode(std::span<const std::uint8_t> bytes) {
  Header h;
  Reader r = open_message(bytes, h);
  switch (h.kind) {
    case MessageKind::Keyframe:
      if (h.version == kVersion2) return decode_keyframe_v2_body(r, bytes.first(h.length - kCrcBytes), nullptr);
      return decode_keyframe_body(r, h);
    case MessageKind::OgChangeset: return decode_changeset_body(r, h);
    case MessageKind::RawScan: return decode_raw_scan_body(r, h);
  }
  fail(LinkError::Code::UnknownKind, "kind " + std::to_string(static_cast<int>(h.kind)));
}

std::vector<std::span<const std::uint8_t>> split_messages(std::span<const std::uint8_t> bytes) {
  std::vector<std::span<const std::uint8_t>> out;
  std::size_t pos = 0;
  while (pos < bytes.size()) {
    const auto rest = bytes.subspan(pos);
    Header h;
    try {
      h = peek_header(rest);
    } catch (const LinkError& e) {
      throw LinkError(e.code(), std::string(e.what()) + " (message at byte offset " + std::to_string(pos) + ")");
    }
    if (rest.size() < h.length)
      fail(LinkError::Code::Truncated, "message at byte offset " + std::to_string(pos) + " declares " +
                                           std::to_string(h.length) + " bytes, only " + std::to_string(rest.size()) + " remain");
    out.push_back(rest.first(h.length));
    pos += h.length;
  }
  return out;
}

void save_map(const std::string& path, std::span<const Keyframe> keyframes) {
  std::vector<std::vector<std::uint8_t>> messages;
  messages.reserve(keyframes.size());
  for (const auto& k : keyframes) messages.push_back(encode_keyframe(k));  // validate all before writing
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw std::runtime_error("save_map: cannot open " + path + " for writing");
  for (const auto& m : messages) out.write(reinterpret_cast<const char*>(m.data()), static_cast<std::streamsize>(m.size()));
  out.close();  // buffered bytes reach the file here: a full disk shows up on close
  if (!out) throw std::runtime_error("save_map: writing " + path + " failed (disk full?)");
}

std::vector<Keyframe> load_map(const std::string& path) {
  const std::string data = io::read_file_bytes(path);  // bounded by input_limits().max_bytes
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(data.data()), data.size());
  std::vector<Keyframe> keyframes;
  try {
    const auto spans = split_messages(bytes);
    keyframes.reserve(spans.size());
    for (std::size_t i = 0; i < spans.size(); ++i) {
      try {
        keyframes.push_back(decode_keyframe(spans[i]));
      } catch (const LinkError& e) {
        const auto offset = static_cast<std::size_t>(spans[i].data() - bytes.data());
        throw LinkError(e.code(), std::string(e.what()) + " (message " + std::to_string(i) + " at byte offset " +
                                      std::to_string(offset) + ")");
      }
    }
  } catch (const LinkError& e) {
    throw LinkError(e.code(), path + ": " + e.what());
  }
  return keyframes;
}

// ---------------------------------------------------------------------------------------------
// Ledger

void Ledger::record(std::string_view method, MessageKind kind, std::size_t bytes, double t_s) {
  if (!std::isfinite(t_s) || t_s < 0.0 || t_s > 1e7)
    throw std::invalid_argument("Ledger::record: time " + std::to_string(t_s) + " s is not in [0, 1e7]");
  if (method.empty()) throw std::invalid_argument("Ledger::record: empty method name");
  auto it = methods_.find(method);
  if (it == methods_.end()) it = methods_.emplace(std::string(method), PerMethod{}).first;
  auto& m = it->second;
  const auto bin = static_cast<std::size_t>(std::floor(t_s));
  seconds_ = std::max(seconds_, bin + 1);
  if (m.bins.size() <= bin) m.bins.resize(bin + 1, 0);
  m.bins[bin] += bytes;
  m.bytes_by_kind[kind] += bytes;
  ++m.messages;
}

void Ledger::record(std::string_view method, std::span<const std::uint8_t> message, double t_s) {
  const Header h = peek_header(message);
  record(method, h.kind, message.size(), t_s);
}

std::uint64_t Ledger::total_bytes() const {
  std::uint64_t s = 0;
  for (const auto& [name, m] : methods_)
    for (const auto& [k, b] : m.bytes_by_kind) s += b;
  return s;
}

std::uint64_t Ledger::total_bytes(std::string_view method) const {
  const auto it = methods_.find(method);
  if (it == methods_.end()) return 0;
  std::uint64_t s = 0;
  for (const auto& [k, b] : it->second.bytes_by_kind) s += b;
  return s;
}

std::uint64_t Ledger::total_bytes(std::string_view method, MessageKind kind) const {
  const auto it = methods_.find(method);
  if (it == methods_.end()) return 0;
  const auto k = it->second.bytes_by_kind.find(kind);
  return k == it->second.bytes_by_kind.end() ? 0 : k->second;
}

std::uint64_t Ledger::message_count(std::string_view method) const {
  const auto it = methods_.find(method);
  return it == methods_.end() ? 0 : it->second.messages;
}

std::vector<std::string> Ledger::methods() const {
  std::vector<std::string> out;
  for (const auto& [name, m] : methods_) out.push_back(name);
  return out;
}

std::vector<std::uint64_t> Ledger::bytes_per_second(std::string_view method) const {
  std::vector<std::uint64_t> out(seconds_, 0);
  const auto it = methods_.find(method);
  if (it != methods_.end()) std::copy(it->second.bins.begin(), it->second.bins.end(), out.begin());
  return out;
}

std::vector<std::uint64_t> Ledger::cumulative_bytes(std::string_view method) const {
  auto out = bytes_per_second(method);
  std::uint64_t s = 0;
  for (auto& v : out) v = (s += v);
  return out;
}

void Ledger::write_csv(std::ostream& out) const {
  out << "second,method,bytes,cumulative_bytes\n";
  for (const auto& [name, m] : methods_) {
    const auto per = bytes_per_second(name);
    std::uint64_t cum = 0;
    for (std::size_t s = 0; s < per.size(); ++s) {
      cum += per[s];
      out << s << ',' << name << ',' << per[s] << ',' << cum << '\n';
    }
  }
}

}  // namespace gmmx::link
