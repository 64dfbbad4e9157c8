#pragma once
// Shared by the libFuzzer targets of tests/fuzz/: the input as a string, and the one rule every
// target checks: a decoder either returns or throws one of its documented errors; anything else
// (a crash, a sanitizer report, another exception, an allocation above libFuzzer's limit, a time
// above its timeout) is a finding.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace gmmx::fuzz {

inline std::string bytes(const std::uint8_t* data, std::size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

/// A property of a decoded value that must hold (e.g. a decoded message re-encodes): aborts, so
/// libFuzzer records the input.
inline void require(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz property violated: %s\n", what);
    std::abort();
  }
}

}  // namespace gmmx::fuzz
