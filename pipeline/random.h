#pragma once
// The counter-based random numbers of gmmx (DESIGN: Random123 Philox4x32-10): a draw is a pure
// function of (seed, counter), so a seed gives the same numbers on every thread count and backend.
// The device kernels draw through kernels/gmm_sample.h, which computes the same Philox rounds.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>

#include <Random123/philox.h>

namespace gmmx::random {

/// Philox4x32-10 of the counter (c0, c1, c2, c3) under the 64-bit key `seed`: four 32-bit words.
inline std::array<std::uint32_t, 4> philox(std::uint32_t c0, std::uint32_t c1, std::uint32_t c2, std::uint32_t c3,
                                           std::uint64_t seed) {
  r123::Philox4x32 gen;
  const r123::Philox4x32::ctr_type ctr = {{c0, c1, c2, c3}};
  const r123::Philox4x32::key_type key = {{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32)}};
  const auto out = gen(ctr, key);
  return {out[0], out[1], out[2], out[3]};
}

/// Uniform in [0, 1) with 53 random bits, from two words.
inline double uniform53(std::uint32_t a, std::uint32_t b) {
  const std::uint64_t bits = (static_cast<std::uint64_t>(a) << 21) ^ (static_cast<std::uint64_t>(b) >> 11);
  return static_cast<double>(bits & ((std::uint64_t{1} << 53) - 1)) * 0x1.0p-53;
}

/// Uniform in [0, 1) with the 24 high bits of a word (a float's precision).
inline double uniform24(std::uint32_t a) { return static_cast<double>(a >> 8) * 0x1.0p-24; }

/// Uniform in [0, 1): a / 2^32.
inline double uniform32(std::uint32_t a) { return static_cast<double>(a) * 0x1.0p-32; }

/// Uniform in (0, 1]: (a + 1) / 2^32, safe under a logarithm.
inline double uniform32_nonzero(std::uint32_t a) { return (static_cast<double>(a) + 1.0) * 0x1.0p-32; }

/// Two independent N(0, 1) values from u1 in (0, 1] and u2 in [0, 1) (Box-Muller), in T's precision.
template <class T>
std::array<T, 2> box_muller(T u1, T u2) {
  const T rad = std::sqrt(T(-2) * std::log(u1));
  const T th = static_cast<T>(2.0 * std::numbers::pi) * u2;
  return {rad * std::cos(th), rad * std::sin(th)};
}

/// Uniform draws of one stream: draw n is uniform24 of Philox(stream, n, tag, 0) under the seed (the
/// procedural worlds' generators, one tag per world kind).
class UniformStream {
 public:
  UniformStream(std::uint64_t seed, std::uint32_t stream, std::uint32_t tag) : seed_(seed), stream_(stream), tag_(tag) {}
  double uniform() { return uniform24(philox(stream_, counter_++, tag_, 0, seed_)[0]); }  ///< [0, 1)
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Uniform integer in [lo, hi].
  int integer(int lo, int hi) { return std::min(hi, lo + static_cast<int>(uniform() * double(hi - lo + 1))); }

 private:
  std::uint64_t seed_;
  std::uint32_t stream_;
  std::uint32_t tag_;
  std::uint32_t counter_ = 0;
};

}  // namespace gmmx::random
