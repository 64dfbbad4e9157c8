#pragma once
// Decoding a ROS sensor_msgs/PointCloud2 into gmmx points, for any field layout: x, y and z stored
// as float32 or float64 at any offsets within any point_step, rows of row_step bytes (padding
// allowed), either byte order (is_bigendian), extra fields (intensity, ring, t, ...) ignored.
// Organised clouds mark missing returns with NaN points: points with a non-finite x, y or z are
// dropped and counted. Sizes and values follow the input policy (pipeline/io/input_limits.h): the
// layout is checked against the bytes present before anything is allocated, and a finite coordinate
// beyond max_coordinate_m is refused. Every problem is a FormatError naming the message (`name`:
// topic and stamp) and the field.
//
// The structs are plain C++17 so ROS glue, which compiles as C++17 (pipeline/ros/bag_reader.h),
// fills them without seeing any other gmmx header.

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/types.h"

namespace gmmx::io {

/// sensor_msgs/PointField's datatype constants.
enum PointFieldType : std::uint8_t {
  kInt8 = 1,
  kUint8 = 2,
  kInt16 = 3,
  kUint16 = 4,
  kInt32 = 5,
  kUint32 = 6,
  kFloat32 = 7,
  kFloat64 = 8,
};

struct PointCloud2Field {
  std::string name;
  std::uint32_t offset = 0;
  std::uint8_t datatype = 0;
  std::uint32_t count = 0;
};

/// A sensor_msgs/PointCloud2 as stored (header fields kept for naming and poses).
struct PointCloud2 {
  std::string topic;
  std::string frame_id;
  double stamp_s = 0.0;
  std::uint32_t height = 0, width = 0, point_step = 0, row_step = 0;
  bool is_bigendian = false;
  bool is_dense = false;
  std::vector<PointCloud2Field> fields;
  std::vector<std::uint8_t> data;
};

struct DecodedCloud {
  Points points;                  ///< 3 x N float32, row by row, in the message's frame
  std::size_t dropped_non_finite = 0;
};

/// Throws FormatError naming `name` (e.g. "/velodyne_points at 1317022137.5 s") for a missing or
/// non-float x/y/z field, a field outside point_step, a point_step wider than the row, data shorter
/// than height x row_step, more points than max_points, or a coordinate beyond the limit.
DecodedCloud decode_pointcloud2(const PointCloud2& cloud, const std::string& name);

/// Size in bytes of one element of a PointField datatype (0 for an unknown type).
std::size_t point_field_size(std::uint8_t datatype);

}  // namespace gmmx::io
