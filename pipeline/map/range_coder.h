#pragma once
// An adaptive binary range coder (the LZMA scheme: 32-bit range, 11-bit probabilities, carry
// propagation through a cached byte; probabilities move 1/16 of the way after every bit, faster than
// LZMA's 1/32, because a message of a few hundred components has little to learn from) and the integer
// binarisation link format v2 codes its fields with: a zero flag, a sign, and an Exp-Golomb
// magnitude whose prefix bits and mantissa bits each have their own adaptive probability.
//
// Adaptive models need no tables in the message or in the decoder: each message starts from
// p = 1/2 for every bit and learns its own statistics, so a message decodes on its own.
//
// The decoder reads at most the bytes it is given; reading past them yields zero bytes and counts
// an overrun, which the caller turns into an error (a valid stream never overruns).

#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace gmmx::link::rc {

inline constexpr int kProbBits = 11;
inline constexpr std::uint16_t kProbInit = 1u << (kProbBits - 1);  ///< p(0) = 1/2
inline constexpr int kAdaptShift = 4;
inline constexpr std::uint32_t kTop = 1u << 24;

using Prob = std::uint16_t;

class Encoder {
 public:
  explicit Encoder(std::vector<std::uint8_t>& out) : out_(out) {}

  void bit(Prob& p, unsigned b) {
    const std::uint32_t bound = (range_ >> kProbBits) * p;
    if (b == 0) {
      range_ = bound;
      p = static_cast<Prob>(p + (((1u << kProbBits) - p) >> kAdaptShift));
    } else {
      low_ += bound;
      range_ -= bound;
      p = static_cast<Prob>(p - (p >> kAdaptShift));
    }
    while (range_ < kTop) {
      range_ <<= 8;
      shift_low();
    }
  }

  /// Writes the bytes that pin the final interval. Call once, at the end.
  void flush() {
    for (int i = 0; i < 5; ++i) shift_low();
  }

 private:
  void shift_low() {
    if (static_cast<std::uint32_t>(low_) < 0xFF000000u || (low_ >> 32) != 0) {
      const auto carry = static_cast<std::uint8_t>(low_ >> 32);
      std::uint8_t temp = cache_;
      do {
        // The very first cached byte is always 0 and carries nothing: it is not written (the
        // decoder starts as if it had read it).
        if (started_) out_.push_back(static_cast<std::uint8_t>(temp + carry));
        started_ = true;
        temp = 0xFF;
      } while (--cache_size_ != 0);
      cache_ = static_cast<std::uint8_t>(low_ >> 24);
    }
    ++cache_size_;
    low_ = (low_ & 0x00FFFFFFu) << 8;
  }

  std::vector<std::uint8_t>& out_;
  std::uint64_t low_ = 0;
  std::uint32_t range_ = 0xFFFFFFFFu;
  std::uint8_t cache_ = 0;
  std::uint64_t cache_size_ = 1;
  bool started_ = false;
};

class Decoder {
 public:
  explicit Decoder(std::span<const std::uint8_t> in) : in_(in) {
    for (int i = 0; i < 4; ++i) code_ = (code_ << 8) | next();
  }

  unsigned bit(Prob& p) {
    const std::uint32_t bound = (range_ >> kProbBits) * p;
    unsigned b;
    if (code_ < bound) {
      range_ = bound;
      p = static_cast<Prob>(p + (((1u << kProbBits) - p) >> kAdaptShift));
      b = 0;
    } else {
      code_ -= bound;
      range_ -= bound;
      p = static_cast<Prob>(p - (p >> kAdaptShift));
      b = 1;
    }
    while (range_ < kTop) {
      range_ <<= 8;
      code_ = (code_ << 8) | next();
    }
    return b;
  }

  /// Bytes asked for beyond the input (0 for a valid stream).
  std::size_t overrun() const { return overrun_; }
  std::size_t consumed() const { return pos_; }

 private:
  std::uint32_t next() {
    if (pos_ < in_.size()) return in_[pos_++];
    ++overrun_;
    return 0;
  }
  std::span<const std::uint8_t> in_;
  std::size_t pos_ = 0;
  std::size_t overrun_ = 0;
  std::uint32_t code_ = 0;
  std::uint32_t range_ = 0xFFFFFFFFu;
};

/// Largest Exp-Golomb exponent: magnitudes below 2^kMaxExponent (2^40, far above any code: a
/// coordinate of 1e7 m at a 1 um step is 2^34). A longer prefix is corrupt input.
inline constexpr int kMaxExponent = 40;

/// The adaptive model of one integer field: zero flag, sign, prefix bit k (exponent > k?), and the
/// mantissa bits under each exponent (the top kModelledMantissaBits of them modelled, the rest at 1/2).
struct IntModel {
  static constexpr int kModelledMantissaBits = 6;
  Prob zero = kProbInit;
  Prob sign = kProbInit;
  std::array<Prob, kMaxExponent> prefix;
  std::array<std::array<Prob, (1u << kModelledMantissaBits)>, kMaxExponent> mantissa;
  IntModel() {
    prefix.fill(kProbInit);
    for (auto& m : mantissa) m.fill(kProbInit);
  }
};

/// Codes v (|v| < 2^kMaxExponent; the caller guarantees it).
inline void put_int(Encoder& e, IntModel& m, std::int64_t v, bool is_signed) {
  e.bit(m.zero, v == 0 ? 0u : 1u);
  if (v == 0) return;
  if (is_signed) e.bit(m.sign, v < 0 ? 1u : 0u);
  const auto mag = static_cast<std::uint64_t>(v < 0 ? -v : v);
  const int n = std::bit_width(mag) - 1;  // mag in [2^n, 2^(n+1))
  for (int k = 0; k < n; ++k) e.bit(m.prefix[static_cast<std::size_t>(k)], 1u);
  if (n < kMaxExponent - 1) e.bit(m.prefix[static_cast<std::size_t>(n)], 0u);
  // Mantissa bits, most significant first; the first kModelledMantissaBits walk a bit tree.
  unsigned node = 1;
  Prob flat = kProbInit;
  for (int i = n - 1; i >= 0; --i) {
    const unsigned b = static_cast<unsigned>((mag >> i) & 1u);
    if (n - 1 - i < IntModel::kModelledMantissaBits) {
      e.bit(m.mantissa[static_cast<std::size_t>(n)][node], b);
      node = (node << 1) | b;
    } else {
      flat = kProbInit;  // unmodelled low bits cost one bit each
      e.bit(flat, b);
    }
  }
}

/// Decodes what put_int wrote. Returns false for a prefix longer than any encoder writes.
inline bool get_int(Decoder& d, IntModel& m, bool is_signed, std::int64_t& v) {
  v = 0;
  if (d.bit(m.zero) == 0) return true;
  const bool negative = is_signed && d.bit(m.sign) == 1;
  int n = 0;
  while (n < kMaxExponent - 1 && d.bit(m.prefix[static_cast<std::size_t>(n)]) == 1) ++n;
  if (n >= kMaxExponent - 1) return false;
  std::uint64_t mag = 1;
  unsigned node = 1;
  Prob flat = kProbInit;
  for (int i = n - 1; i >= 0; --i) {
    unsigned b;
    if (n - 1 - i < IntModel::kModelledMantissaBits) {
      b = d.bit(m.mantissa[static_cast<std::size_t>(n)][node]);
      node = (node << 1) | b;
    } else {
      flat = kProbInit;
      b = d.bit(flat);
    }
    mag = (mag << 1) | b;
  }
  v = negative ? -static_cast<std::int64_t>(mag) : static_cast<std::int64_t>(mag);
  return true;
}

}  // namespace gmmx::link::rc
