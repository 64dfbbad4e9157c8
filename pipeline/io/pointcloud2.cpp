#include "pipeline/io/pointcloud2.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#include "pipeline/io/input_limits.h"

namespace gmmx::io {

std::size_t point_field_size(std::uint8_t datatype) {
  switch (datatype) {
    case kInt8:
    case kUint8: return 1;
    case kInt16:
    case kUint16: return 2;
    case kInt32:
    case kUint32:
    case kFloat32: return 4;
    case kFloat64: return 8;
    default: return 0;
  }
}

namespace {

[[noreturn]] void fail(const std::string& name, const std::string& what) { throw FormatError(name + ": PointCloud2 " + what); }

std::string field_list(const PointCloud2& c) {
  std::string s;
  for (const auto& f : c.fields) s += (s.empty() ? "" : ", ") + printable(f.name);
  return s.empty() ? "none" : s;
}

/// One coordinate field, checked against the layout.
struct Coordinate {
  std::uint32_t offset = 0;
  bool f64 = false;
};

Coordinate coordinate(const PointCloud2& c, const char* axis, const std::string& name) {
  const auto it = std::find_if(c.fields.begin(), c.fields.end(), [&](const PointCloud2Field& f) { return f.name == axis; });
  if (it == c.fields.end()) fail(name, std::string("has no '") + axis + "' field (fields: " + field_list(c) + ")");
  if (it->datatype != kFloat32 && it->datatype != kFloat64)
    fail(name, std::string("field '") + axis + "' has datatype " + std::to_string(it->datatype) +
                   ": x, y and z must be FLOAT32 (7) or FLOAT64 (8)");
  if (it->count < 1) fail(name, std::string("field '") + axis + "' has count 0");
  const std::uint64_t end = std::uint64_t{it->offset} + point_field_size(it->datatype);
  if (end > c.point_step)
    fail(name, std::string("field '") + axis + "' at offset " + std::to_string(it->offset) + " ends at byte " +
                   std::to_string(end) + ", beyond point_step " + std::to_string(c.point_step));
  return {it->offset, it->datatype == kFloat64};
}

template <class T>
T load(const std::uint8_t* p, bool swap) {
  using U = std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint64_t>;
  U u;
  std::memcpy(&u, p, sizeof u);
  if (swap) {
    if constexpr (sizeof(T) == 4)
      u = __builtin_bswap32(u);
    else
      u = __builtin_bswap64(u);
  }
  return std::bit_cast<T>(u);
}

double value(const std::uint8_t* point, const Coordinate& c, bool swap) {
  return c.f64 ? load<double>(point + c.offset, swap) : static_cast<double>(load<float>(point + c.offset, swap));
}

}  // namespace

DecodedCloud decode_pointcloud2(const PointCloud2& c, const std::string& name) {
  if (c.point_step == 0 && std::uint64_t{c.width} * c.height > 0) fail(name, "has point_step 0");
  const Coordinate cx = coordinate(c, "x", name), cy = coordinate(c, "y", name), cz = coordinate(c, "z", name);
  const std::uint64_t row_bytes = std::uint64_t{c.width} * c.point_step;
  if (c.height > 1 && row_bytes > c.row_step)
    fail(name, "rows of width " + std::to_string(c.width) + " x point_step " + std::to_string(c.point_step) +
                   " bytes do not fit row_step " + std::to_string(c.row_step));
  // A single-row cloud may leave row_step 0 (some publishers do); its row is width x point_step.
  const std::uint64_t step = c.height > 1 ? c.row_step : std::max<std::uint64_t>(c.row_step, row_bytes);
  const std::uint64_t need = c.height == 0 ? 0 : (std::uint64_t{c.height} - 1) * step + row_bytes;
  if (need > c.data.size())
    fail(name, "declares " + std::to_string(c.height) + " rows of " + std::to_string(c.width) + " points (" +
                   std::to_string(need) + " bytes) but holds " + std::to_string(c.data.size()) + " bytes of data");
  const std::uint64_t n = std::uint64_t{c.width} * c.height;
  check_count(static_cast<std::size_t>(n), c.data.size(), std::max<std::size_t>(1, c.point_step), input_limits().max_points,
              "max_points", name, "points");

  DecodedCloud out;
  // No points (width or height 0): nothing to read, and a height of 4e9 empty rows must not be walked.
  if (n == 0) return out;
  const bool swap = c.is_bigendian != (std::endian::native == std::endian::big);
  out.points.resize(3, static_cast<Eigen::Index>(n));
  Eigen::Index k = 0;
  for (std::uint32_t r = 0; r < c.height; ++r) {
    const std::uint8_t* row = c.data.data() + r * step;
    for (std::uint32_t i = 0; i < c.width; ++i) {
      const std::uint8_t* p = row + std::uint64_t{i} * c.point_step;
      const double v[3] = {value(p, cx, swap), value(p, cy, swap), value(p, cz, swap)};
      if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2])) {
        ++out.dropped_non_finite;
        continue;
      }
      float f[3];
      for (int a = 0; a < 3; ++a)
        if (!to_coordinate(v[a], &f[a]))
          fail(name, "point " + std::to_string(std::uint64_t{r} * c.width + i) + " (row " + std::to_string(r) +
                         "): " + std::string(1, "xyz"[a]) + " = " + short_number(v[a]) + " m is beyond +-" +
                         short_number(input_limits().max_coordinate_m) + " m (the input limit max_coordinate_m)");
      out.points.col(k++) = Eigen::Vector3f(f[0], f[1], f[2]);
    }
  }
  out.points.conservativeResize(3, k);
  return out;
}

}  // namespace gmmx::io
