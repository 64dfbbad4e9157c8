// ROS sensor_msgs/PointCloud2 decoding (pipeline/io/pointcloud2.h), the part of the bag reader that
// gmmx implements (rosbag_storage deserialises the message into the struct). The input is the
// message's layout and then its data:
//   height, width, point_step, row_step (uint32 LE), flags (bit 0: is_bigendian), field count (at
//   most 8), per field: name (one byte: x, y, z, intensity or ring), offset (uint32), datatype
//   (uint8), count (uint32); the remaining bytes are `data`.
// A cloud that decodes has one column per finite point (the rest counted as dropped) and every
// coordinate within the input limit.
#include <array>
#include <cstring>

#include "pipeline/io/input_limits.h"
#include "pipeline/io/pointcloud2.h"
#include "tests/fuzz/fuzz_common.h"

namespace {

/// Reads a little-endian T at *at, advancing it; false when fewer bytes remain.
template <class T>
bool take(const std::uint8_t* data, std::size_t size, std::size_t* at, T* v) {
  if (size - *at < sizeof(T)) return false;
  std::memcpy(v, data + *at, sizeof(T));
  *at += sizeof(T);
  return true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace gmmx;
  static const std::array<const char*, 5> kNames = {"x", "y", "z", "intensity", "ring"};
  io::PointCloud2 c;
  std::size_t at = 0;
  std::uint8_t flags = 0, fields = 0;
  if (!take(data, size, &at, &c.height) || !take(data, size, &at, &c.width) || !take(data, size, &at, &c.point_step) ||
      !take(data, size, &at, &c.row_step) || !take(data, size, &at, &flags) || !take(data, size, &at, &fields))
    return 0;
  c.is_bigendian = (flags & 1) != 0;
  for (std::uint8_t f = 0; f < fields % 9; ++f) {
    io::PointCloud2Field field;
    std::uint8_t name = 0;
    if (!take(data, size, &at, &name) || !take(data, size, &at, &field.offset) ||
        !take(data, size, &at, &field.datatype) || !take(data, size, &at, &field.count))
      return 0;
    field.name = kNames[name % kNames.size()];
    c.fields.push_back(field);
  }
  c.data.assign(data + at, data + size);
  try {
    const io::DecodedCloud d = io::decode_pointcloud2(c, "fuzz");
    fuzz::require(static_cast<std::uint64_t>(d.points.cols()) + d.dropped_non_finite == std::uint64_t{c.width} * c.height,
                  "one column per finite point");
    for (Eigen::Index i = 0; i < d.points.cols(); ++i)
      for (int a = 0; a < 3; ++a) fuzz::require(io::is_coordinate(d.points(a, i)), "coordinates within the limit");
  } catch (const io::FormatError&) {
  }
  return 0;
}
