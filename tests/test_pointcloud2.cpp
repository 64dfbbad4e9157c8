// The PointCloud2 decoder (pipeline/io/pointcloud2.h) over field layouts built byte by byte: packed
// float32, float64 at shuffled offsets with extra fields and padding, big-endian data, organised
// clouds with NaN points and padded rows; the layout and value errors name the message and the field.
// With ROS present, a cloud laid out and filled by sensor_msgs' own PointCloud2Modifier/Iterator
// decodes to the points it was given.
#include <cmath>
#include <cstring>
#include <limits>

#include <gtest/gtest.h>

#include "pipeline/io/input_limits.h"
#include "pipeline/io/pointcloud2.h"
#ifdef GMMX_HAVE_ROSBAG
#include "support/bag_writer.h"
#endif

namespace gmmx {
namespace {

using io::PointCloud2;
using io::PointCloud2Field;

/// Writes v at p in the given byte order.
template <class T>
void put(std::uint8_t* p, T v, bool big_endian) {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian) std::reverse(b, b + sizeof(T));
  std::memcpy(p, b, sizeof(T));
}

struct Layout {
  std::uint32_t point_step = 12;
  std::uint32_t x = 0, y = 4, z = 8;
  bool f64 = false;
  bool big_endian = false;
  std::uint32_t height = 1;
  std::uint32_t row_padding = 0;
  std::vector<PointCloud2Field> extra;  ///< filled with 0xAB bytes
};

/// Points p (3 x N, N divisible by height) encoded with the layout.
PointCloud2 encode(const std::vector<Eigen::Vector3d>& p, const Layout& l) {
  PointCloud2 c;
  c.height = l.height;
  c.width = static_cast<std::uint32_t>(p.size() / l.height);
  c.point_step = l.point_step;
  c.row_step = c.width * l.point_step + l.row_padding;
  c.is_bigendian = l.big_endian;
  const std::uint8_t type = l.f64 ? io::kFloat64 : io::kFloat32;
  c.fields = {{"x", l.x, type, 1}, {"y", l.y, type, 1}, {"z", l.z, type, 1}};
  c.fields.insert(c.fields.end(), l.extra.begin(), l.extra.end());
  c.data.assign(std::size_t{c.row_step} * c.height, 0xAB);
  for (std::size_t i = 0; i < p.size(); ++i) {
    std::uint8_t* q = c.data.data() + (i / c.width) * c.row_step + (i % c.width) * c.point_step;
    const std::uint32_t off[3] = {l.x, l.y, l.z};
    for (int a = 0; a < 3; ++a) {
      if (l.f64)
        put<double>(q + off[a], p[i][a], l.big_endian);
      else
        put<float>(q + off[a], static_cast<float>(p[i][a]), l.big_endian);
    }
  }
  return c;
}

std::vector<Eigen::Vector3d> sample_points(std::size_t n) {
  std::vector<Eigen::Vector3d> p;
  for (std::size_t i = 0; i < n; ++i) {
    const double a = 0.1 * static_cast<double>(i);
    p.emplace_back(3.0 * std::cos(a), 3.0 * std::sin(a), 0.01 * static_cast<double>(i) - 1.0);
  }
  return p;
}

void expect_points(const io::DecodedCloud& d, const std::vector<Eigen::Vector3d>& p) {
  ASSERT_EQ(static_cast<std::size_t>(d.points.cols()), p.size());
  for (std::size_t i = 0; i < p.size(); ++i)
    EXPECT_EQ(d.points.col(static_cast<Eigen::Index>(i)), p[i].cast<float>()) << "point " << i;
}

TEST(PointCloud2, PackedFloat32) {
  const auto p = sample_points(50);
  const io::DecodedCloud d = io::decode_pointcloud2(encode(p, Layout{}), "test");
  expect_points(d, p);
  EXPECT_EQ(d.dropped_non_finite, 0u);
}

TEST(PointCloud2, Float64AtShuffledOffsetsWithExtraFieldsAndPadding) {
  const auto p = sample_points(40);
  Layout l;
  l.f64 = true;
  l.point_step = 48;
  l.z = 0;
  l.x = 16;
  l.y = 32;
  l.extra = {{"intensity", 8, io::kFloat32, 1}, {"ring", 12, io::kUint16, 1}, {"t", 24, io::kFloat64, 1}};
  expect_points(io::decode_pointcloud2(encode(p, l), "test"), p);
}

TEST(PointCloud2, BigEndianFloat32AndFloat64) {
  const auto p = sample_points(30);
  for (bool f64 : {false, true}) {
    Layout l;
    l.big_endian = true;
    l.f64 = f64;
    l.point_step = f64 ? 32 : 20;
    l.x = f64 ? 8 : 4;
    l.y = f64 ? 16 : 8;
    l.z = f64 ? 24 : 12;
    expect_points(io::decode_pointcloud2(encode(p, l), "test"), p);
  }
}

TEST(PointCloud2, OrganisedCloudWithNanPointsAndPaddedRows) {
  auto p = sample_points(64);
  Layout l;
  l.height = 8;
  l.row_padding = 7;
  l.point_step = 16;
  l.extra = {{"intensity", 12, io::kFloat32, 1}};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<Eigen::Vector3d> kept;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (i % 5 == 2) p[i] = Eigen::Vector3d(nan, nan, nan);
    else if (i % 11 == 3) p[i].z() = std::numeric_limits<double>::infinity();
    else kept.push_back(p[i]);
  }
  const io::DecodedCloud d = io::decode_pointcloud2(encode(p, l), "test");
  expect_points(d, kept);
  EXPECT_EQ(d.dropped_non_finite, p.size() - kept.size());
}

TEST(PointCloud2, EmptyCloudDecodesToNoPoints) {
  PointCloud2 c = encode({}, Layout{});
  c.width = 0;
  EXPECT_EQ(io::decode_pointcloud2(c, "test").points.cols(), 0);
}

TEST(PointCloud2, BillionsOfEmptyRowsDecodeToNoPointsWithoutWalkingThem) {
  // The fuzzer's timeout: width 0, height 2^32 - 1, row_step 0 is a valid empty layout.
  PointCloud2 c = encode({}, Layout{});
  c.width = 0;
  c.height = 0xFFFFFFFFu;
  c.row_step = 0;
  EXPECT_EQ(io::decode_pointcloud2(c, "test").points.cols(), 0);
}

/// The decoder's error message for a cloud, or "" if it decodes.
std::string error_of(const PointCloud2& c) {
  try {
    io::decode_pointcloud2(c, "/points at 12.5 s");
  } catch (const io::FormatError& e) {
    return e.what();
  }
  return "";
}

TEST(PointCloud2, LayoutErrorsNameTheMessageAndTheField) {
  const auto p = sample_points(10);
  const PointCloud2 good = encode(p, Layout{});
  auto contains = [](const std::string& msg, const std::string& part) {
    EXPECT_NE(msg.find(part), std::string::npos) << "'" << msg << "' lacks '" << part << "'";
    EXPECT_NE(msg.find("/points at 12.5 s"), std::string::npos) << msg;
  };
  {
    PointCloud2 c = good;
    c.fields.pop_back();  // no z
    contains(error_of(c), "no 'z' field (fields: x, y)");
  }
  {
    PointCloud2 c = good;
    c.fields[1].datatype = io::kInt16;
    contains(error_of(c), "field 'y' has datatype 3");
  }
  {
    PointCloud2 c = good;
    c.fields[2].offset = 10;  // a float32 at 10 ends at 14 > point_step 12
    contains(error_of(c), "beyond point_step 12");
  }
  {
    PointCloud2 c = good;
    c.data.resize(c.data.size() - 1);
    contains(error_of(c), "holds 119 bytes");
  }
  {
    PointCloud2 c = good;
    c.height = 2;
    c.width = 5;
    c.row_step = 50;  // 5 x 12 = 60 bytes do not fit
    contains(error_of(c), "do not fit row_step 50");
  }
  {
    PointCloud2 c = good;
    c.point_step = 0;
    contains(error_of(c), "point_step 0");
  }
  {
    PointCloud2 c = good;
    c.width = 0xffffffffu;
    c.height = 0xffffffffu;
    c.row_step = 0xffffffffu;
    EXPECT_FALSE(error_of(c).empty());  // 2^64 points: refused before anything is allocated
  }
  {
    std::vector<Eigen::Vector3d> far = p;
    far[4].x() = 3e7;
    contains(error_of(encode(far, Layout{})), "point 4 (row 0): x = 3e+07 m is beyond");
  }
}

TEST(PointCloud2, MaxPointsLimitIsHonoured) {
  const io::InputLimits before = io::input_limits();
  io::InputLimits small = before;
  small.max_points = 5;
  io::set_input_limits(small);
  const std::string msg = error_of(encode(sample_points(10), Layout{}));
  io::set_input_limits(before);
  EXPECT_NE(msg.find("max_points"), std::string::npos) << msg;
}

#ifdef GMMX_HAVE_ROSBAG
TEST(PointCloud2, SensorMsgsOwnIteratorLayoutDecodesToItsPoints) {
  const auto p = sample_points(33);
  std::vector<float> xyz, intensity;
  for (std::size_t i = 0; i < p.size(); ++i) {
    for (int a = 0; a < 3; ++a) xyz.push_back(static_cast<float>(p[i][a]));
    intensity.push_back(static_cast<float>(i));
  }
  const PointCloud2 c = test::ros_encoded_cloud(xyz, intensity);
  EXPECT_EQ(c.point_step, 16u);
  expect_points(io::decode_pointcloud2(c, "ros"), p);
}
#else
TEST(PointCloud2, SensorMsgsOwnIteratorLayoutDecodesToItsPoints) {
  GTEST_SKIP() << "skipped: gmmx was configured without ROS bag support (librosbag-dev, libtf2-dev absent)";
}
#endif

}  // namespace
}  // namespace gmmx
