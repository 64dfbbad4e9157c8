// Point cloud readers and writers: round trips of every format and encoding, hand-built files with
// unusual field types, corrupted files, the LZF codec, and the real scans in ../shared/data.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

#include <gtest/gtest.h>

#include "pipeline/io/lzf.h"
#include "pipeline/io/point_cloud_io.h"
#include "support/test_support.h"

namespace gmmx::io {
namespace {

using test::expect_format_error;

std::string dir() {
  static const std::string d = test::temp_dir("io_point_cloud");
  return d;
}

void write_bytes(const std::string& path, const std::string& data) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(data.data(), static_cast<std::streamsize>(data.size()));
}

std::string read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

PointCloud random_cloud(int n, bool with_intensity, unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-80.0f, 80.0f);
  PointCloud c;
  c.points.resize(3, n);
  for (int i = 0; i < n; ++i) c.points.col(i) << u(rng), u(rng), u(rng) * 0.1f;
  if (with_intensity)
    for (int i = 0; i < n; ++i) c.intensity.push_back(std::abs(u(rng)));
  return c;
}

void expect_equal(const PointCloud& a, const PointCloud& b, bool intensity) {
  ASSERT_EQ(a.points.cols(), b.points.cols());
  // Text writers use the shortest decimal that round-trips float32, so every format is exact.
  EXPECT_TRUE(a.points == b.points);
  if (intensity) {
    ASSERT_EQ(a.intensity.size(), b.intensity.size());
    for (std::size_t i = 0; i < a.intensity.size(); ++i) EXPECT_EQ(a.intensity[i], b.intensity[i]) << i;
  }
}

struct RoundTripCase {
  std::string name;
  std::string ext;
  PcdEncoding pcd = PcdEncoding::Binary;
  PlyEncoding ply = PlyEncoding::BinaryLittleEndian;
  bool keeps_intensity = true;
};

class RoundTrip : public ::testing::TestWithParam<RoundTripCase> {};

TEST_P(RoundTrip, ExactForEveryEncoding) {
  const auto& c = GetParam();
  for (bool bz2 : {false, true}) {
    for (int n : {0, 1, 1000}) {
      const PointCloud cloud = random_cloud(n, true);
      const std::string path = dir() + "/rt_" + c.name + std::to_string(n) + c.ext + (bz2 ? ".bz2" : "");
      write_point_cloud(path, cloud, c.pcd, c.ply);
      const PointCloud back = read_point_cloud(path);
      SCOPED_TRACE(path);
      expect_equal(cloud, back, c.keeps_intensity);
      EXPECT_EQ(back.dropped_non_finite, 0u);
      if (!c.keeps_intensity) {
        EXPECT_TRUE(back.intensity.empty());
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    AllFormats, RoundTrip,
    ::testing::Values(RoundTripCase{"pcd_ascii", ".pcd", PcdEncoding::Ascii},
                      RoundTripCase{"pcd_binary", ".pcd", PcdEncoding::Binary},
                      RoundTripCase{"pcd_compressed", ".pcd", PcdEncoding::BinaryCompressed},
                      RoundTripCase{"ply_ascii", ".ply", PcdEncoding::Binary, PlyEncoding::Ascii},
                      RoundTripCase{"ply_le", ".ply", PcdEncoding::Binary, PlyEncoding::BinaryLittleEndian},
                      RoundTripCase{"ply_be", ".ply", PcdEncoding::Binary, PlyEncoding::BinaryBigEndian},
                      RoundTripCase{"xyz", ".xyz", PcdEncoding::Binary, PlyEncoding::Ascii, false},
                      RoundTripCase{"kitti", ".bin"}),
    [](const ::testing::TestParamInfo<RoundTripCase>& param_info) { return param_info.param.name; });

TEST(PointCloudIo, EncodingNamesParseAndPrintAsInTheHeaders) {
  EXPECT_EQ(parse_pcd_encoding("ascii"), PcdEncoding::Ascii);
  EXPECT_EQ(parse_pcd_encoding("binary"), PcdEncoding::Binary);
  EXPECT_EQ(parse_pcd_encoding("binary_compressed"), PcdEncoding::BinaryCompressed);
  EXPECT_THROW(parse_pcd_encoding("Binary"), std::invalid_argument);
  EXPECT_THROW(parse_pcd_encoding(""), std::invalid_argument);
  for (const PlyEncoding e : {PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian, PlyEncoding::BinaryBigEndian}) {
    PointCloud c;
    c.points = Points::Random(3, 4);
    const std::string path = ::testing::TempDir() + "/enc_" + std::string(to_string(e)) + ".ply";
    write_point_cloud(path, c, PcdEncoding::Binary, e);
    const std::string bytes = read_file_bytes(path);
    EXPECT_NE(bytes.find("\nformat " + std::string(to_string(e)) + " 1.0\n"), std::string::npos) << to_string(e);
    EXPECT_EQ(read_point_cloud(path).points, c.points) << to_string(e);
  }
}

TEST(PointCloudIo, FormatFromPath) {
  EXPECT_EQ(format_from_path("a/b.PCD"), CloudFormat::Pcd);
  EXPECT_EQ(format_from_path("x.ply"), CloudFormat::Ply);
  EXPECT_EQ(format_from_path("x.txt"), CloudFormat::Xyz);
  EXPECT_EQ(format_from_path("scan.dat.bz2"), CloudFormat::Xyz);
  EXPECT_EQ(format_from_path("000001.bin"), CloudFormat::KittiBin);
  expect_format_error([] { format_from_path("cloud.las"); }, "cloud.las", "unknown point cloud extension");
}

TEST(PointCloudIo, PcdDropsAndCountsNonFiniteRows) {
  for (auto enc : {PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed}) {
    PointCloud cloud = random_cloud(50, true);
    cloud.points(0, 3) = std::numeric_limits<float>::quiet_NaN();
    cloud.points(2, 10) = std::numeric_limits<float>::infinity();
    cloud.points.col(20).setConstant(std::numeric_limits<float>::quiet_NaN());
    const std::string path = dir() + "/nan" + std::to_string(static_cast<int>(enc)) + ".pcd";
    write_point_cloud(path, cloud, enc);
    const PointCloud back = read_point_cloud(path);
    EXPECT_EQ(back.dropped_non_finite, 3u);
    ASSERT_EQ(back.points.cols(), 47);
    ASSERT_EQ(back.intensity.size(), 47u);
    EXPECT_TRUE(back.points.col(3) == cloud.points.col(4));  // rows after a dropped one shift up
    EXPECT_EQ(back.intensity[46], cloud.intensity[49]);
  }
}

TEST(PointCloudIo, OtherFormatsRejectNonFinite) {
  PointCloud cloud = random_cloud(5, false);
  cloud.points(1, 2) = std::numeric_limits<float>::quiet_NaN();
  for (const std::string ext : {".ply", ".xyz", ".bin"}) {
    const std::string path = dir() + "/nan_w" + ext;
    expect_format_error([&] { write_point_cloud(path, cloud); }, path, "point 2 has a non-finite coordinate");
  }
  const std::string ply = dir() + "/nan.ply";
  write_bytes(ply, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
                   "end_header\n1 2 3\n4 nan 6\n");
  expect_format_error([&] { read_point_cloud(ply); }, ply, "vertex 1 has a non-finite coordinate");
  const std::string xyz = dir() + "/nan.xyz";
  write_bytes(xyz, "# comment\n1 2 3\n\n4 5 inf\n");
  expect_format_error([&] { read_point_cloud(xyz); }, xyz, "line 4: non-finite coordinate");
  const std::string bin = dir() + "/nan.bin";
  const float rec[8] = {1, 2, 3, 0, 4, std::numeric_limits<float>::quiet_NaN(), 6, 0};
  write_bytes(bin, std::string(reinterpret_cast<const char*>(rec), sizeof(rec)));
  expect_format_error([&] { read_point_cloud(bin); }, bin, "record 1 has a non-finite coordinate");
}

TEST(PointCloudIo, IntensitySizeMismatchIsRejected) {
  PointCloud cloud = random_cloud(5, false);
  cloud.intensity = {1.0f, 2.0f};
  EXPECT_THROW(write_point_cloud(dir() + "/bad.pcd", cloud), std::invalid_argument);
}

// A PCD with fields of every type and size, counts > 1, padding and x y z not first.
struct MixedRow {
  std::uint8_t ring;
  double x;
  float normal[3];
  std::int16_t pad;
  float y;
  std::int64_t z_unused;
  double z;
  std::uint16_t intensity;
};

std::string mixed_header(const std::string& data, std::size_t n) {
  return "# hand-made\nVERSION 0.7\nFIELDS ring x normal _ y stamp z intensity\nSIZE 1 8 4 2 4 8 8 2\n"
         "TYPE U F F I F I F U\nCOUNT 1 1 3 1 1 1 1 1\nWIDTH " + std::to_string(n) + "\nHEIGHT 1\n"
         "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(n) + "\nDATA " + data + "\n";
}

std::vector<MixedRow> mixed_rows() {
  std::vector<MixedRow> rows;
  for (int i = 0; i < 7; ++i)
    rows.push_back(MixedRow{static_cast<std::uint8_t>(i), 1.5 * i, {0.1f, 0.2f, 0.3f}, -7, -0.25f * i, -99,
                            100.0 + i, static_cast<std::uint16_t>(1000 + i)});
  rows[4].x = std::nan("");
  return rows;
}

template <class T>
void put(std::string* s, T v) {
  s->append(reinterpret_cast<const char*>(&v), sizeof(T));
}

void put_field(std::string* s, const MixedRow& r, int f) {
  switch (f) {
    case 0: put(s, r.ring); break;
    case 1: put(s, r.x); break;
    case 2: for (float v : r.normal) put(s, v); break;
    case 3: put(s, r.pad); break;
    case 4: put(s, r.y); break;
    case 5: put(s, r.z_unused); break;
    case 6: put(s, r.z); break;
    default: put(s, r.intensity); break;
  }
}

void check_mixed(const PointCloud& c) {
  const auto rows = mixed_rows();
  ASSERT_EQ(c.points.cols(), 6);
  EXPECT_EQ(c.dropped_non_finite, 1u);
  ASSERT_EQ(c.intensity.size(), 6u);
  int k = 0;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (i == 4) continue;
    EXPECT_EQ(c.points(0, k), static_cast<float>(rows[i].x));
    EXPECT_EQ(c.points(1, k), rows[i].y);
    EXPECT_EQ(c.points(2, k), static_cast<float>(rows[i].z));
    EXPECT_EQ(c.intensity[static_cast<std::size_t>(k)], static_cast<float>(rows[i].intensity));
    ++k;
  }
}

TEST(PointCloudIo, PcdFieldsOfAnyTypeSizeAndCount) {
  const auto rows = mixed_rows();
  std::string binary, soa, ascii;
  for (const auto& r : rows)
    for (int f = 0; f < 8; ++f) put_field(&binary, r, f);
  for (int f = 0; f < 8; ++f)
    for (const auto& r : rows) put_field(&soa, r, f);
  for (const auto& r : rows) {
    std::ostringstream l;
    l.precision(17);
    l << int(r.ring) << ' ' << r.x << " 0.1 0.2 0.3 " << r.pad << ' ' << r.y << ' ' << r.z_unused << ' ' << r.z
      << ' ' << r.intensity << '\n';
    ascii += l.str();
  }
  const std::string p1 = dir() + "/mixed_bin.pcd", p2 = dir() + "/mixed_cmp.pcd", p3 = dir() + "/mixed_asc.pcd";
  write_bytes(p1, mixed_header("binary", rows.size()) + binary);
  const std::string c = lzf_compress(soa);
  std::string cmp = mixed_header("binary_compressed", rows.size());
  put(&cmp, static_cast<std::uint32_t>(c.size()));
  put(&cmp, static_cast<std::uint32_t>(soa.size()));
  write_bytes(p2, cmp + c);
  write_bytes(p3, mixed_header("ascii", rows.size()) + ascii);
  for (const auto& p : {p1, p2, p3}) {
    SCOPED_TRACE(p);
    check_mixed(read_point_cloud(p));
  }
}

class PcdCorruption : public ::testing::Test {
 protected:
  void SetUp() override {
    cloud_ = random_cloud(20, true);
    write_point_cloud(dir() + "/good_b.pcd", cloud_, PcdEncoding::Binary);
    write_point_cloud(dir() + "/good_a.pcd", cloud_, PcdEncoding::Ascii);
    write_point_cloud(dir() + "/good_c.pcd", cloud_, PcdEncoding::BinaryCompressed);
  }
  std::string variant(const std::string& good, const std::string& tag, const std::string& from, const std::string& to) {
    std::string s = read_bytes(dir() + "/" + good);
    const auto at = s.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) s.replace(at, from.size(), to);
    const std::string path = dir() + "/" + tag + ".pcd";
    write_bytes(path, s);
    return path;
  }
  PointCloud cloud_;
};

TEST_F(PcdCorruption, TruncatedBinary) {
  std::string s = read_bytes(dir() + "/good_b.pcd");
  s.resize(s.size() - 5);
  const std::string p = dir() + "/trunc_b.pcd";
  write_bytes(p, s);
  expect_format_error([&] { read_point_cloud(p); }, p, "data shorter than declared");
}

TEST_F(PcdCorruption, TrailingBinaryData) {
  const std::string p = dir() + "/trail_b.pcd";
  write_bytes(p, read_bytes(dir() + "/good_b.pcd") + "junk");
  expect_format_error([&] { read_point_cloud(p); }, p, "4 bytes after the declared 20 points");
}

TEST_F(PcdCorruption, PointsDisagreesWithWidthTimesHeight) {
  const auto p = variant("good_b.pcd", "points_mismatch", "POINTS 20", "POINTS 19");
  expect_format_error([&] { read_point_cloud(p); }, p, "POINTS 19 but WIDTH*HEIGHT = 20*1 = 20");
}

TEST_F(PcdCorruption, DeclaredMoreThanData) {
  auto p = variant("good_b.pcd", "more_b", "WIDTH 20\nHEIGHT 1", "WIDTH 10\nHEIGHT 3");
  p = variant("more_b.pcd", "more_b2", "POINTS 20", "POINTS 30");
  expect_format_error([&] { read_point_cloud(p); }, p, "data shorter than declared");
  auto a = variant("good_a.pcd", "more_a", "WIDTH 20", "WIDTH 21");
  a = variant("more_a.pcd", "more_a2", "POINTS 20", "POINTS 21");
  expect_format_error([&] { read_point_cloud(a); }, a, "data shorter than declared: 20 rows");
  auto f = variant("good_a.pcd", "fewer_a", "WIDTH 20", "WIDTH 19");
  f = variant("fewer_a.pcd", "fewer_a2", "POINTS 20", "POINTS 19");
  expect_format_error([&] { read_point_cloud(f); }, f, "more rows than the declared POINTS 19");
}

TEST_F(PcdCorruption, HeaderCountsDisagree) {
  const auto p = variant("good_b.pcd", "sizes", "SIZE 4 4 4 4", "SIZE 4 4 4");
  expect_format_error([&] { read_point_cloud(p); }, p, "4 FIELDS but 3 SIZE");
}

TEST_F(PcdCorruption, UnknownTypeKeywordAndSizes) {
  auto p = variant("good_b.pcd", "type", "TYPE F F F F", "TYPE F F F Q");
  expect_format_error([&] { read_point_cloud(p); }, p, "unknown field type 'Q'");
  p = variant("good_b.pcd", "fsize", "SIZE 4 4 4 4", "SIZE 4 4 4 2");
  expect_format_error([&] { read_point_cloud(p); }, p, "TYPE F with SIZE 2");
  p = variant("good_b.pcd", "keyword", "VIEWPOINT", "VIEWPIONT");
  expect_format_error([&] { read_point_cloud(p); }, p, "unknown header keyword 'VIEWPIONT'");
  p = variant("good_b.pcd", "enc", "DATA binary", "DATA zip");
  expect_format_error([&] { read_point_cloud(p); }, p, "unknown DATA encoding 'zip'");
  p = variant("good_b.pcd", "noz", "FIELDS x y z intensity", "FIELDS x y q intensity");
  expect_format_error([&] { read_point_cloud(p); }, p, "FIELDS must include x, y and z");
  p = variant("good_b.pcd", "dup", "FIELDS x y z intensity", "FIELDS x y z x");
  expect_format_error([&] { read_point_cloud(p); }, p, "field 'x' listed twice");
}

TEST_F(PcdCorruption, AsciiRowWithWrongColumnCountOrJunk) {
  std::string s = read_bytes(dir() + "/good_a.pcd");
  const auto data = s.find("DATA ascii\n") + 11;
  const auto eol = s.find('\n', data);
  std::string bad = s;
  bad.insert(eol, " 7");
  const std::string p = dir() + "/cols.pcd";
  write_bytes(p, bad);
  expect_format_error([&] { read_point_cloud(p); }, p, "5 values, the header declares 4 per point");
  bad = s;
  bad.replace(data, 1, "x");
  const std::string q = dir() + "/junk.pcd";
  write_bytes(q, bad);
  expect_format_error([&] { read_point_cloud(q); }, q, "is not a number");
}

TEST_F(PcdCorruption, CompressedSizesAndCorruptStream) {
  const std::string s = read_bytes(dir() + "/good_c.pcd");
  const auto body = s.find("DATA binary_compressed\n") + 23;
  std::string t = s;
  t.resize(t.size() - 3);
  const std::string p1 = dir() + "/c_trunc.pcd";
  write_bytes(p1, t);
  expect_format_error([&] { read_point_cloud(p1); }, p1, "binary_compressed data truncated");
  t = s;
  const std::uint32_t wrong = 12345;
  std::memcpy(t.data() + body + 4, &wrong, 4);
  const std::string p2 = dir() + "/c_usize.pcd";
  write_bytes(p2, t);
  expect_format_error([&] { read_point_cloud(p2); }, p2, "uncompressed size 12345 does not match");
  // A back reference of offset 8192 as the very first LZF token.
  t = s.substr(0, body);
  const std::string lzf = "\xff\x05\xff";
  put(&t, static_cast<std::uint32_t>(lzf.size()));
  put(&t, static_cast<std::uint32_t>(20 * 16));
  t += lzf;
  const std::string p3 = dir() + "/c_ref.pcd";
  write_bytes(p3, t);
  expect_format_error([&] { read_point_cloud(p3); }, p3, "before the start of the output");
}

TEST(Lzf, KnownVectorAndRoundTrips) {
  // Literal 'a' (control 0), then a back reference of length 7+0+2 = 9 at offset 0+1 (control
  // 0xE0, extra length 0, offset low byte 0): liblzf's encoding of ten 'a's.
  const std::string v("\x00" "a" "\xe0\x00\x00", 5);
  EXPECT_EQ(lzf_decompress(v.data(), v.size(), 10, "vec"), std::string(10, 'a'));
  std::mt19937 rng(3);
  for (std::size_t n : {0u, 1u, 2u, 3u, 31u, 32u, 33u, 1000u, 100000u}) {
    std::string random(n, '\0'), repetitive(n, '\0');
    for (std::size_t i = 0; i < n; ++i) {
      random[i] = static_cast<char>(rng());
      repetitive[i] = static_cast<char>("abcabcabd"[i % 9] + (i % 1000 == 0));
    }
    for (const auto& in : {random, repetitive}) {
      const std::string c = lzf_compress(in);
      EXPECT_EQ(lzf_decompress(c.data(), c.size(), in.size(), "rt"), in) << n;
    }
    if (n >= 1000) {
      EXPECT_LT(lzf_compress(repetitive).size(), n / 10);
    }
  }
}

TEST(Lzf, CorruptStreamsThrow) {
  const std::string trunc_lit("\x05" "ab", 3);  // a 6-byte literal run with 2 bytes
  EXPECT_THROW(lzf_decompress(trunc_lit.data(), trunc_lit.size(), 6, "t"), FormatError);
  const std::string trunc_ref("\x00" "a" "\xe0", 3);  // back reference missing its bytes
  EXPECT_THROW(lzf_decompress(trunc_ref.data(), trunc_ref.size(), 10, "t"), FormatError);
  const std::string v("\x00" "a" "\xe0\x00\x00", 5);
  EXPECT_THROW(lzf_decompress(v.data(), v.size(), 9, "t"), FormatError);   // longer than declared
  EXPECT_THROW(lzf_decompress(v.data(), v.size(), 11, "t"), FormatError);  // shorter than declared
  const std::string early("\x00" "a" "\x20\x01", 4);  // offset 2 with one byte written
  EXPECT_THROW(lzf_decompress(early.data(), early.size(), 4, "t"), FormatError);
}

TEST(PlyCorruption, TruncatedUnknownAndMissing) {
  const PointCloud cloud = random_cloud(10, true);
  const std::string good = dir() + "/good.ply";
  write_point_cloud(good, cloud, PcdEncoding::Binary, PlyEncoding::BinaryLittleEndian);
  std::string s = read_bytes(good);
  const std::string p1 = dir() + "/ply_trunc.ply";
  write_bytes(p1, s.substr(0, s.size() - 1));
  expect_format_error([&] { read_point_cloud(p1); }, p1, "10 rows of element vertex: more than the 159 bytes left");  // header vs body
  const std::string p2 = dir() + "/ply_type.ply";
  std::string t = s;
  t.replace(t.find("property float y"), 16, "property quad y");
  write_bytes(p2, t);
  expect_format_error([&] { read_point_cloud(p2); }, p2, "unknown type 'quad'");
  const std::string p3 = dir() + "/ply_noend.ply";
  write_bytes(p3, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n");
  expect_format_error([&] { read_point_cloud(p3); }, p3, "no end_header");
  const std::string p4 = dir() + "/ply_noz.ply";
  write_bytes(p4, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n");
  expect_format_error([&] { read_point_cloud(p4); }, p4, "needs x, y and z");
  const std::string p5 = dir() + "/ply_short.ply";
  write_bytes(p5, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                  "end_header\n1 2 3\n4 5 6\n");
  expect_format_error([&] { read_point_cloud(p5); }, p5, "3 rows of element vertex: more than the 13 bytes left");
  const std::string p6 = dir() + "/ply_extra.ply";
  write_bytes(p6, s + "x");
  expect_format_error([&] { read_point_cloud(p6); }, p6, "1 bytes of data after the last declared element");
  const std::string p7 = dir() + "/ply_magic.ply";
  write_bytes(p7, "plx\n");
  expect_format_error([&] { read_point_cloud(p7); }, p7, "not a PLY file");
  const std::string p8 = dir() + "/ply_kw.ply";
  write_bytes(p8, "ply\nformat ascii 1.0\nelemnt vertex 1\nend_header\n");
  expect_format_error([&] { read_point_cloud(p8); }, p8, "unknown header keyword 'elemnt'");
}

TEST(Ply, SkipsOtherPropertiesAndElements) {
  // Big-endian doubles, a uchar colour, a face element before the vertices and one after.
  std::string s =
      "ply\nformat binary_big_endian 1.0\ncomment test\nelement camera 1\nproperty list uchar int ids\n"
      "property float fov\nelement vertex 2\nproperty uchar red\nproperty double x\nproperty double y\n"
      "property double z\nproperty list uint8 float extra\nproperty ushort intensity\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n";
  auto be = [&](auto v) {
    unsigned char b[sizeof(v)];
    std::memcpy(b, &v, sizeof(v));
    for (std::size_t i = sizeof(v); i-- > 0;) s += static_cast<char>(b[i]);
  };
  be(std::uint8_t{2});
  be(std::int32_t{5});
  be(std::int32_t{6});
  be(1.5f);
  for (int v = 0; v < 2; ++v) {
    be(std::uint8_t{200});
    be(1.0 + v);
    be(-2.0 * v);
    be(1e-3 * v);
    be(std::uint8_t{1});
    be(9.0f);
    be(static_cast<std::uint16_t>(300 + v));
  }
  be(std::uint8_t{3});
  be(std::int32_t{0});
  be(std::int32_t{1});
  be(std::int32_t{0});
  const std::string p = dir() + "/skip.ply";
  write_bytes(p, s);
  const PointCloud c = read_point_cloud(p);
  ASSERT_EQ(c.points.cols(), 2);
  EXPECT_EQ(c.points(0, 1), 2.0f);
  EXPECT_EQ(c.points(1, 1), -2.0f);
  EXPECT_EQ(c.points(2, 1), 1e-3f);
  EXPECT_EQ(c.intensity[1], 301.0f);
}

TEST(XyzAndKitti, CorruptionsNameFileAndLine) {
  const std::string x1 = dir() + "/few.xyz";
  write_bytes(x1, "1 2 3\n4 5\n");
  expect_format_error([&] { read_point_cloud(x1); }, x1, "line 2: expected at least 3 numbers");
  const std::string x2 = dir() + "/word.xyz";
  write_bytes(x2, "1,2,3\n4 five 6\n");
  expect_format_error([&] { read_point_cloud(x2); }, x2, "line 2: 'five' is not a number");
  const std::string k = dir() + "/short.bin";
  write_bytes(k, std::string(33, '\0'));
  expect_format_error([&] { read_point_cloud(k); }, k, "size 33 bytes is not a multiple of 16");
  expect_format_error([&] { read_point_cloud(dir() + "/absent.pcd"); }, "absent.pcd", "cannot open file");
  const std::string bz = dir() + "/bad.xyz.bz2";
  write_bytes(bz, "BZh9 this is not bzip2");
  expect_format_error([&] { read_point_cloud(bz); }, bz, "bzip2");
}

TEST(XyzAndKitti, ExtraColumnsAndCommentsAreIgnored) {
  const std::string x = dir() + "/cols.xyz";
  write_bytes(x, "# x y z r g b\n1 2 3 255 0 0\n  4\t5 6 # trailing\n\n+7e0,-8,9.5\n");
  const PointCloud c = read_point_cloud(x);
  ASSERT_EQ(c.points.cols(), 3);
  EXPECT_EQ(c.points(0, 2), 7.0f);
  EXPECT_EQ(c.points(1, 2), -8.0f);
  EXPECT_EQ(c.points(2, 2), 9.5f);
}

// The real scans: counts documented in ../shared/data/README.md, and coordinate sums against an
// independent numpy parse of the same bytes.
double numpy_sum(const std::string& path, const char* mode) {
  const std::string script =
      std::string(GMMX_PYTHON) + " -c \"import numpy as np,bz2,sys\n"
      "p=sys.argv[1]\n"
      "if sys.argv[2]=='pcd':\n"
      "  d=open(p,'rb').read(); i=d.index(b'DATA binary\\n')+12; a=np.frombuffer(d[i:],dtype='<f4').reshape(-1,4)\n"
      "else:\n"
      "  a=np.loadtxt(bz2.open(p,'rt'))\n"
      "print(repr(float(a[:,:3].astype(np.float64).sum())), a.shape[0])\" " + path + " " + mode;
  std::string out;
  EXPECT_EQ(test::run_command(script, &out), 0) << out;
  return std::stod(out);
}

double sum_xyz(const PointCloud& c) {
  double s = 0.0;
  for (Eigen::Index i = 0; i < c.points.cols(); ++i)
    for (int k = 0; k < 3; ++k) s += static_cast<double>(c.points(k, i));
  return s;
}

/// (min, max) range; plain loops (Eigen's AVX-512 min/max reductions trip GCC 12's
/// -Wmaybe-uninitialized).
std::pair<float, float> range_extent(const PointCloud& c) {
  float lo = std::numeric_limits<float>::infinity(), hi = 0.0f;
  for (Eigen::Index i = 0; i < c.points.cols(); ++i) {
    const float r = c.points.col(i).norm();
    lo = std::min(lo, r);
    hi = std::max(hi, r);
  }
  return {lo, hi};
}

// float32 -> double sums of ~1e5 values of ~10 m agree to this (different summation orders).
constexpr double kSumTolerance = 1e-6;

TEST(RealScans, VelodyneHdl32) {
  GMMX_SHARED_DATA_OR_SKIP(a, "velodyne-hdl32/251370668.pcd");
  GMMX_SHARED_DATA_OR_SKIP(b, "velodyne-hdl32/251371071.pcd");
  const PointCloud ca = read_point_cloud(a);
  const PointCloud cb = read_point_cloud(b);
  EXPECT_EQ(ca.points.cols() + static_cast<Eigen::Index>(ca.dropped_non_finite), 69088);
  EXPECT_EQ(cb.points.cols() + static_cast<Eigen::Index>(cb.dropped_non_finite), 69792);
  EXPECT_EQ(ca.dropped_non_finite, 0u);
  EXPECT_EQ(ca.intensity.size(), 69088u);
  EXPECT_NEAR(sum_xyz(ca), numpy_sum(a, "pcd"), kSumTolerance * std::abs(sum_xyz(ca)) + 1e-3);
  EXPECT_NEAR(sum_xyz(cb), numpy_sum(b, "pcd"), kSumTolerance * std::abs(sum_xyz(cb)) + 1e-3);
  // Every return lies within the HDL-32's 78 m range (README).
  EXPECT_LE(range_extent(ca).second, 80.0f);
}

TEST(RealScans, OctomapFr079Bzip2Text) {
  GMMX_SHARED_DATA_OR_SKIP(p, "octomap-fr079/scan.dat.bz2");
  const PointCloud c = read_point_cloud(p);
  EXPECT_EQ(c.points.cols(), 88206);
  EXPECT_EQ(c.points(0, 0), -0.0434742f);
  EXPECT_EQ(c.points(1, 0), -4.82982f);
  EXPECT_EQ(c.points(2, 0), 0.499645f);
  EXPECT_NEAR(sum_xyz(c), numpy_sum(p, "dat"), kSumTolerance * std::abs(sum_xyz(c)) + 1e-2);
  const auto [lo, hi] = range_extent(c);
  EXPECT_GT(lo, 0.4f);  // README: 0.47-29 m
  EXPECT_LT(hi, 30.0f);
}

}  // namespace
}  // namespace gmmx::io
