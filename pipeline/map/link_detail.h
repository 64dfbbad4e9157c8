#pragma once
// Internal to the link codec (link.cpp, link_v2.cpp): the little-endian writer and bounds-checked
// reader, the error helper, and the pose and GMM checks that the v1 and v2 encoders and decoders
// share, so both versions refuse the same content.

#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/link.h"

namespace gmmx::link::detail {

[[noreturn]] void fail(LinkError::Code code, const std::string& what);

class Writer {
 public:
  explicit Writer(std::size_t reserve) { bytes_.reserve(reserve); }
  void u16(std::uint16_t v) { put(v, 2); }
  void u32(std::uint32_t v) { put(v, 4); }
  void u64(std::uint64_t v) { put(v, 8); }
  void f32(float v) { u32(std::bit_cast<std::uint32_t>(v)); }
  void f64(double v) { u64(std::bit_cast<std::uint64_t>(v)); }
  std::vector<std::uint8_t>& bytes() { return bytes_; }

 private:
  void put(std::uint64_t v, int n) {
    for (int i = 0; i < n; ++i) bytes_.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  std::vector<std::uint8_t> bytes_;
};

class Reader {
 public:
  Reader(std::span<const std::uint8_t> bytes, std::size_t pos) : bytes_(bytes), pos_(pos) {}
  std::uint16_t u16() { return static_cast<std::uint16_t>(get(2)); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(get(4)); }
  std::uint64_t u64() { return get(8); }
  float f32() { return std::bit_cast<float>(u32()); }
  double f64() { return std::bit_cast<double>(u64()); }
  std::size_t pos() const { return pos_; }
  std::size_t remaining() const { return bytes_.size() - pos_; }

 private:
  std::uint64_t get(int n) {
    if (remaining() < static_cast<std::size_t>(n))
      fail(LinkError::Code::Truncated, "field at byte " + std::to_string(pos_) + " runs past the message");
    std::uint64_t v = 0;
    for (int i = 0; i < n; ++i) v |= static_cast<std::uint64_t>(bytes_[pos_ + static_cast<std::size_t>(i)]) << (8 * i);
    pos_ += static_cast<std::size_t>(n);
    return v;
  }
  std::span<const std::uint8_t> bytes_;
  std::size_t pos_;
};

/// Writes the 12-byte header of a message of `length` bytes.
void write_header(Writer& w, MessageKind kind, std::size_t length, std::uint16_t version);
/// Appends the CRC32C of everything written; throws std::logic_error unless the message then has
/// `expected` bytes (expected = 0: any length, for variable-length encodings).
std::vector<std::uint8_t> finish(Writer& w, std::size_t expected);
/// LinkError(Oversized) above kMaxMessageBytes.
void check_size(std::size_t bytes, const char* what);
/// LinkError(InvalidContent) naming `what` unless every coordinate is within the input limit.
void check_translation(const Eigen::Vector3d& t, const std::string& what);
/// Pose as 3 f64 translation + 4 f64 unit quaternion (56 bytes); refuses non-rigid or out-of-range poses.
void write_pose(Writer& w, const Pose& T_W_S, const char* what);
Pose read_pose(Reader& r);
/// Empty string if the component is valid (finite, weight in [0, 1], SPD covariance), else the reason.
std::string component_problem(const GaussianComponent& c);
/// Empty if the mixture's counts and weights are within the input policy, else the reason.
std::string gmm_problem(const Gmm& gmm);
/// Common decoder prologue: header, exact size, CRC. Returns a reader positioned after the header.
Reader open_message(std::span<const std::uint8_t> bytes, Header& header);

}  // namespace gmmx::link::detail
