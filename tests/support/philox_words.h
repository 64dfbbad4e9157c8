#pragma once
// Counter-based random words for tests (Random123 Philox4x32-10): block c of a stream is
// Philox((c, 0, 0, 0), key (seed, tag)), four words each, so a seed draws the same inputs on every
// platform and thread count.
#include <algorithm>
#include <cstdint>

#include <Random123/philox.h>

namespace gmmx::test {

class PhiloxWords {
 public:
  /// first: the counter of the stream's first block.
  PhiloxWords(std::uint32_t seed, std::uint32_t tag, std::uint32_t first = 0) : key_{{seed, tag}}, counter_(first) {}

  std::uint32_t next() {
    if (used_ == 4) {
      block_ = gen_(r123::Philox4x32::ctr_type{{counter_++, 0, 0, 0}}, key_);
      used_ = 0;
    }
    return block_.v[used_++];
  }
  /// Uniform double in [0, 1) from a word's 24 high bits.
  double unit() { return static_cast<double>(next() >> 8) * (1.0 / 16777216.0); }
  double operator()() { return unit(); }
  /// Uniform float in [lo, hi) from a word's 24 high bits.
  float uniform(float lo, float hi) { return lo + (hi - lo) * (static_cast<float>(next() >> 8) * (1.0f / 16777216.0f)); }
  /// Integer in [lo, hi]: a word modulo the range's size.
  int integer(int lo, int hi) { return lo + static_cast<int>(next() % static_cast<std::uint32_t>(hi - lo + 1)); }
  /// Integer in [0, n) from uniform(0, n).
  int below(int n) { return std::min(n - 1, static_cast<int>(uniform(0.0f, static_cast<float>(n)))); }

 private:
  r123::Philox4x32 gen_;
  r123::Philox4x32::key_type key_;
  r123::Philox4x32::ctr_type block_{};
  std::uint32_t counter_;
  int used_ = 4;
};

}  // namespace gmmx::test
