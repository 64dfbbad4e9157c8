#pragma once
// Helpers shared by the point cloud codecs of pipeline/io (PCD, PLY, XYZ, KITTI, LZF): errors that
// name the file, number formatting and the per-value checks of the input policy. Internal to io.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <limits>
#include <string>

#include "pipeline/io/input_limits.h"

namespace gmmx::io::detail {

[[noreturn]] inline void fail(const std::string& file, const std::string& what) { throw FormatError(file + ": " + what); }

inline void append_float(std::string* out, float v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);  // shortest representation that round-trips
  out->append(buf, r.ptr);
}

template <class T>
inline void append_binary(std::string* out, T v, bool swap) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (swap) std::reverse(b, b + sizeof(T));
  out->append(reinterpret_cast<const char*>(b), sizeof(T));
}

constexpr std::size_t kUnbounded = std::numeric_limits<std::size_t>::max();

[[noreturn]] inline void fail_coordinate(const std::string& file, const char* what, std::size_t row) {
  fail(file, std::string(what) + " " + std::to_string(row) + " has a coordinate beyond +-" +
                 short_number(input_limits().max_coordinate_m) + " m (the input limit max_coordinate_m)");
}

/// An intensity as stored (float32): a finite value beyond the float range is corruption.
inline float to_intensity(double v, const std::string& file, std::size_t row) {
  if (std::isfinite(v) && std::abs(v) > static_cast<double>(std::numeric_limits<float>::max()))
    fail(file, "point " + std::to_string(row) + " has an intensity beyond the float32 range");
  return static_cast<float>(v);
}

}  // namespace gmmx::io::detail
