#pragma once
// The link format v1: the bytes gmmx puts on the radio (Section VI, "data transferred"), and the
// ledger that counts them.
//
// Every message is self-delimiting, little-endian, and protected by a CRC32C:
//
//   offset  size  field
//   0       4     magic "GMXL" (0x47 0x4D 0x58 0x4C)
//   4       2     version (u16) = 1
//   6       2     kind (u16): 1 keyframe, 2 OG changeset, 3 raw scan
//   8       4     total length in bytes (u32), header and CRC included
//   12      ...   payload (by kind, below)
//   len-4   4     CRC32C (Castagnoli, reflected, init/xorout 0xFFFFFFFF) of bytes [0, len-4)
//
// Keyframe payload (kind 1):
//   u64 id, f64 t (s),
//   pose T_W_S: f64 tx, ty, tz (m), f64 qw, qx, qy, qz (unit quaternion, sensor to world),
//   u64 N_o, u64 N_f (support sizes), u32 M_o, u32 M_f (component counts),
//   (M_o + M_f) components, occupied first, each 10 f32 = gmmx::GaussianComponent:
//   cov xx, xy, xz, yy, yz, zz (m^2), mean x, y, z (m), weight.
//   Size: 112 + 40 (M_o + M_f) bytes. The paper counts 40 bytes a component plus one number per GMM;
//   the 112 bytes of header, pose, ids, counts and CRC are the real overhead and are counted too.
// OG changeset payload (kind 2):
//   u64 sequence, f64 t (s), f32 resolution (m), u32 V, then V voxels of 4 f32: x, y, z (m, voxel
//   centre, world frame) and log-odds (the paper's 4 float32 per changed voxel). Size 40 + 16 V.
// Raw scan payload (kind 3):
//   u64 sequence, f64 t (s), pose T_W_S (7 f64 as above), u32 P, then P points of 3 f32 x, y, z (m,
//   sensor frame). Size 92 + 12 P.
//
// Decoding never reads outside the span it is given. It throws LinkError (with a code) on: fewer
// bytes than the header or than the declared length (Truncated), a wrong magic (BadMagic), a version
// other than 1 (UnknownVersion), an unknown kind (UnknownKind), a declared length above
// kMaxMessageBytes (Oversized), a declared length that does not match the payload's counts or the
// span's size (LengthMismatch), a CRC mismatch (CrcMismatch), and content that no encoder writes
// (InvalidContent): NaN/Inf anywhere, a non-unit quaternion, a translation beyond the input
// limit max_coordinate_m, weights outside [0, 1] or not summing to 1 (within kWeightSumTolerance),
// covariances that are not symmetric positive definite, a non-positive resolution, and GMM counts
// outside the input policy (pipeline/io/input_limits.h: more than max_components components, a
// support above max_points, components with support 0), checked before the components are read.

#include <cstddef>
#include <cstdint>
#include <iosfwd>
#include <map>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "pipeline/keyframe.h"
#include "pipeline/types.h"

namespace gmmx::link {

inline constexpr std::uint32_t kMagic = 0x4C584D47u;  ///< "GMXL" read as a little-endian u32
inline constexpr std::uint16_t kVersion = 1;
/// Link format v2: quantised, entropy-coded keyframes (kind 1 only; docs/map.md, "Link format v2").
inline constexpr std::uint16_t kVersion2 = 2;
inline constexpr std::size_t kHeaderBytes = 12;
inline constexpr std::size_t kCrcBytes = 4;
/// Largest message accepted (and produced): 64 MiB, far above a keyframe (200 components = 8 KB) or
/// a full-resolution scan (a 64-beam LiDAR's 130k points = 1.5 MB), low enough that a corrupted
/// length can never make a reader allocate gigabytes.
inline constexpr std::size_t kMaxMessageBytes = std::size_t{64} << 20;

inline constexpr std::size_t kKeyframeFixedBytes = kHeaderBytes + 8 + 8 + 56 + 16 + 8 + kCrcBytes;  // 112
inline constexpr std::size_t kComponentBytes = 40;
inline constexpr std::size_t kChangesetFixedBytes = kHeaderBytes + 8 + 8 + 4 + 4 + kCrcBytes;  // 40
inline constexpr std::size_t kVoxelBytes = 16;
inline constexpr std::size_t kRawScanFixedBytes = kHeaderBytes + 8 + 8 + 56 + 4 + kCrcBytes;  // 92
inline constexpr std::size_t kPointBytes = 12;

enum class MessageKind : std::uint16_t { Keyframe = 1, OgChangeset = 2, RawScan = 3 };
std::string_view to_string(MessageKind kind);

class LinkError : public std::runtime_error {
 public:
  enum class Code { Truncated, BadMagic, UnknownVersion, UnknownKind, Oversized, LengthMismatch, CrcMismatch, InvalidContent,
              WrongKind };
  LinkError(Code code, const std::string& what) : std::runtime_error(what), code_(code) {}
  Code code() const { return code_; }

 private:
  Code code_;
};
std::string_view to_string(LinkError::Code code);

/// One voxel of an OG changeset: centre (m, world frame) and its new log-odds.
struct VoxelUpdate {
  float x = 0.0f, y = 0.0f, z = 0.0f;
  float log_odds = 0.0f;
};

/// The voxels whose log-odds one scan changed (the OG baseline's transmitted map, Section VI).
struct OgChangeset {
  std::uint64_t sequence = 0;
  double t = 0.0;             ///< s
  float resolution_m = 0.2f;  ///< voxel edge, so the receiver can place the centres in its grid
  std::vector<VoxelUpdate> voxels;
};

/// A raw scan as transmitted (the "raw" curve): its pose and its points in the sensor frame.
struct RawScan {
  std::uint64_t sequence = 0;
  double t = 0.0;  ///< s
  Pose T_W_S = Pose::Identity();
  Points points;   ///< 3 x P, sensor frame
};

using Message = std::variant<Keyframe, OgChangeset, RawScan>;

struct Header {
  std::uint16_t version = kVersion;
  MessageKind kind = MessageKind::Keyframe;
  std::uint32_t length = 0;  ///< total bytes, header and CRC included
};

/// CRC32C (Castagnoli) of bytes, init and final xor 0xFFFFFFFF; crc32c("123456789") = 0xE3069283.
/// Uses SSE4.2's crc32 instruction when compiled for it, else a table.
std::uint32_t crc32c(std::span<const std::uint8_t> bytes);

/// Validates the 12-byte header (magic, version, kind, kHeaderBytes + kCrcBytes <= length <=
/// kMaxMessageBytes). Does not need the rest of the message (so a stream reader can frame with it)
/// and does not check the CRC. Throws LinkError.
Header peek_header(std::span<const std::uint8_t> bytes);

/// Encoders. Throw LinkError(InvalidContent) for content the decoder would reject (non-finite
/// values, bad weights or covariances, a non-rigid pose) and LinkError(Oversized) above
/// kMaxMessageBytes, so every encoded message decodes.
std::vector<std::uint8_t> encode_keyframe(const Keyframe& keyframe);
std::vector<std::uint8_t> encode_changeset(const OgChangeset& changeset);
std::vector<std::uint8_t> encode_raw_scan(const RawScan& scan);
std::vector<std::uint8_t> encode(const Message& message);
/// `message` in link format `version` (kVersion or kVersion2; v2 has keyframes only and codes them
/// with the default KeyframeCoding). Throws std::invalid_argument for another version, LinkError as
/// the encoders.
std::vector<std::uint8_t> encode(const Message& message, std::uint16_t version);

/// How link format v2 quantises one GMM. Every step is stored in the message header (as f32; the
/// encoder quantises with the f32 value), so a message decodes on its own. Error bounds per field
/// and the defaults' rate and distortion: docs/link.md.
struct Quantisation {
  /// Means: integers times this step relative to the keyframe's sensor origin; error <= step / 2 per
  /// axis.
  double mean_step_m = 0.02;
  /// The covariance as its Cholesky factor C (Sigma = C C^T, C lower triangular): ln C_ii (the
  /// conditional standard deviations) in steps of this; error <= step / 2, i.e. within 2.5 % for 0.05.
  double log_sd_step = 0.05;
  /// The off-diagonals C_ij (i > j) divided by max(C_ii, ratio_floor_m) (their row's conditional
  /// standard deviation, at least the floor), in steps of this; error <= step / 2 in those units.
  double ratio_step = 0.05;
  /// Weights as integers summing to 2^weight_bits exactly (cumulative rounding of the normalised
  /// weights); error < 2^-weight_bits.
  int weight_bits = 12;
  /// Below this conditional standard deviation (m) the off-diagonals are coded relative to the
  /// floor instead of C_ii: the tilt of a component thinner than the floor is kept to
  /// ratio_step / 2 * floor metres, not to a fraction of its thickness (0: always relative to C_ii).
  double ratio_floor_m = 0.0;

  /// Throws std::invalid_argument naming the field: steps must be finite, mean_step_m in [1e-6, 10] m,
  /// log_sd_step and ratio_step in [1e-4, 1], ratio_floor_m in [0, 10] m, weight_bits in [4, 24].
  void validate(const std::string& path = "Quantisation") const;
  bool operator==(const Quantisation&) const = default;
};

/// The quantisation of a v2 keyframe message's two mixtures. The defaults are chosen for the
/// evaluation's 0.2 m occupancy grid (docs/link.md: the rate-distortion sweep): the surfaces' means
/// to 1 cm (a thin component's samples move across cell faces with its mean), their shapes to 15 %;
/// free space, whose samples only end free rays, coarser.
struct KeyframeCoding {
  Quantisation occupied{0.02, 0.3, 0.3, 8, 0.05};
  Quantisation free{0.1, 0.3, 0.3, 6, 0.1};
  bool operator==(const KeyframeCoding&) const = default;

  void validate(const std::string& path = "KeyframeCoding") const;
};

/// Link format v2 keyframe message (docs/map.md): the same content as v1, quantised as `coding`
/// says, components in canonical (Morton) order, entropy-coded. Throws LinkError(InvalidContent) for
/// content v1 refuses too, std::invalid_argument for an invalid coding.
std::vector<std::uint8_t> encode_keyframe_v2(const Keyframe& keyframe, const KeyframeCoding& coding = {});
/// The quantisation stored in a v2 keyframe message (checks the header and the CRC; LinkError).
KeyframeCoding keyframe_coding(std::span<const std::uint8_t> bytes);

/// Size encode_keyframe would produce, without encoding (for accounting). Likewise the others.
std::size_t keyframe_message_bytes(std::size_t occupied_components, std::size_t free_components);
std::size_t changeset_message_bytes(std::size_t voxels);
std::size_t raw_scan_message_bytes(std::size_t points);

/// Decoders: `bytes` must hold exactly one message (its size equal to the declared length). Throw
/// LinkError as described at the top of this file; the kind-specific ones throw LinkError(WrongKind)
/// for a valid message of another kind.
Keyframe decode_keyframe(std::span<const std::uint8_t> bytes);
OgChangeset decode_changeset(std::span<const std::uint8_t> bytes);
RawScan decode_raw_scan(std::span<const std::uint8_t> bytes);
Message decode(std::span<const std::uint8_t> bytes);

/// Splits a concatenation of messages (a file, a received stream) into one span per message, checking
/// each header and that no message runs past the end. CRCs are checked by the decoders.
std::vector<std::span<const std::uint8_t>> split_messages(std::span<const std::uint8_t> bytes);

/// A GMM map file (.gmmx): the keyframe messages, concatenated, in order; nothing else. An empty file
/// is a map of zero keyframes. save_map throws std::runtime_error when the file cannot be written;
/// load_map throws LinkError (prefixed with the path and the byte offset of the bad message) on any
/// malformed content, a message of another kind included, and std::runtime_error when it cannot read.
void save_map(const std::string& path, std::span<const Keyframe> keyframes);
std::vector<Keyframe> load_map(const std::string& path);

/// Counts the bytes each method (e.g. "gmm", "og", "raw") sent, by message kind, cumulatively and in
/// 1 s bins ([k, k + 1) s of the sender's clock). The evaluation plots data transferred from it.
class Ledger {
 public:
  /// Records one message of `bytes` bytes sent at time t_s >= 0 (s). Throws std::invalid_argument
  /// for a negative, non-finite or absurd (> 1e7 s, about 116 days) time.
  void record(std::string_view method, MessageKind kind, std::size_t bytes, double t_s);
  /// Records an encoded message (its kind from its header, so it must be valid).
  void record(std::string_view method, std::span<const std::uint8_t> message, double t_s);

  std::uint64_t total_bytes() const;
  std::uint64_t total_bytes(std::string_view method) const;
  std::uint64_t total_bytes(std::string_view method, MessageKind kind) const;
  std::uint64_t message_count(std::string_view method) const;
  std::vector<std::string> methods() const;

  /// Bytes sent by `method` in each second bin 0 .. last recorded second (all methods' last second,
  /// so every method's series has the same length).
  std::vector<std::uint64_t> bytes_per_second(std::string_view method) const;
  /// Running sum of bytes_per_second: bytes sent up to the end of each second.
  std::vector<std::uint64_t> cumulative_bytes(std::string_view method) const;

  /// CSV: header "second,method,bytes,cumulative_bytes", one row per (second, method).
  void write_csv(std::ostream& out) const;

 private:
  struct PerMethod {
    std::map<MessageKind, std::uint64_t> bytes_by_kind;
    std::uint64_t messages = 0;
    std::vector<std::uint64_t> bins;  ///< bytes per 1 s bin
  };
  std::map<std::string, PerMethod, std::less<>> methods_;
  std::size_t seconds_ = 0;  ///< number of bins in use across methods
};

}  // namespace gmmx::link

namespace gmmx {
// The link's types and entry points, also under gmmx:: for pipeline code (the generic names
// encode/decode/Message/Header stay in gmmx::link).
using link::decode_changeset;
using link::decode_keyframe;
using link::decode_raw_scan;
using link::encode_changeset;
using link::encode_keyframe;
using link::encode_raw_scan;
using link::Ledger;
using link::LinkError;
using link::load_map;
using link::MessageKind;
using link::OgChangeset;
using link::RawScan;
using link::save_map;
using link::VoxelUpdate;
}  // namespace gmmx
