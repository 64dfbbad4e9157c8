// The input policy (pipeline/io/input_limits.h, docs/input.md) at every reader and decoder: tiny
// inputs that declare huge sizes are refused before the allocation (checked by the process's peak
// resident memory), finite values that overflow their stored type are refused, counts are checked
// against each other, and error messages quote input bytes printably.
#include <sys/resource.h>

#include <bzlib.h>

#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "pipeline/io/input_limits.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/mapping/gmm_json.h"
#include "pipeline/sim/file_source.h"
#include "pipeline/sim/mesh.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

/// Peak resident memory of this process so far, bytes.
std::size_t peak_rss_bytes() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<std::size_t>(u.ru_maxrss) * 1024;
}

/// Memory a refused input may cost: the parse of a few kB plus the test's own strings.
constexpr std::size_t kRefusalMemoryBytes = std::size_t{64} << 20;

/// Runs fn, expects an io::FormatError whose message contains `needle`, and that the peak resident
/// memory grew by less than kRefusalMemoryBytes (the refusal came before the allocation).
template <class Fn>
void expect_cheap_refusal(Fn&& fn, const std::string& needle) {
  const std::size_t before = peak_rss_bytes();
  try {
    fn();
    ADD_FAILURE() << "no FormatError (expected one mentioning \"" << needle << "\")";
  } catch (const io::FormatError& e) {
    EXPECT_THAT(e.what(), HasSubstr(needle));
  }
  EXPECT_LT(peak_rss_bytes() - before, kRefusalMemoryBytes);
}

std::string le32(std::uint32_t v) {
  std::string s(4, '\0');
  std::memcpy(s.data(), &v, 4);
  return s;
}

/// A binary_compressed PCD of x y z float32 declaring `points` points and 10 bytes of LZF data.
std::string compressed_pcd(std::uint32_t points) {
  const std::string n = std::to_string(points);
  std::string pcd = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " + n + "\nHEIGHT 1\nPOINTS " +
                    n + "\nDATA binary_compressed\n";
  return pcd + le32(10) + le32(12 * points) + std::string(10, '\0');
}

TEST(InputPolicy, CompressedPcdDeclaringFourGibIsRefusedBeforeAllocating) {
  // The 82-byte file of the report: 357913941 points of 12 bytes = 4294967292 bytes declared.
  expect_cheap_refusal([&] { io::parse_point_cloud(compressed_pcd(357913941), io::CloudFormat::Pcd, "bomb.pcd"); },
                       "max_points");
  // Within the point limit (120 MB declared), the 10 bytes of LZF data still cannot hold it: LZF
  // expands at most 88 times (a 3-byte back reference copies 264 bytes).
  expect_cheap_refusal([&] { io::parse_point_cloud(compressed_pcd(10000000), io::CloudFormat::Pcd, "bomb.pcd"); },
                       "LZF expands at most 88");
}

TEST(InputPolicy, AsciiPcdWithHugeCountsIsRefusedBeforeAllocating) {
  // 500 fields of COUNT 2^20 declare 5e8 values a point for a file of a few kB.
  std::string fields = "FIELDS x y z", size = "SIZE 4 4 4", type = "TYPE F F F", count = "COUNT 1 1 1";
  for (int f = 0; f < 497; ++f) {
    fields += " f" + std::to_string(f);
    size += " 4";
    type += " F";
    count += " 1048576";
  }
  const std::string pcd = "VERSION 0.7\n" + fields + "\n" + size + "\n" + type + "\n" + count +
                          "\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n0 0 0\n";
  expect_cheap_refusal([&] { io::parse_point_cloud(pcd, io::CloudFormat::Pcd, "counts.pcd"); }, "values a point");
}

TEST(InputPolicy, Bzip2DecompressionStopsAtTheByteLimit) {
  // 257 concatenated bzip2 streams of 1 MiB of zeros each (45 bytes a stream): 1 MiB above the
  // default max_bytes once decompressed, a valid KITTI .bin of all-zero points.
  const std::string path = test::temp_dir("input_policy") + "/zeros.bin.bz2";
  {
    std::vector<char> zeros(1 << 20, '\0');
    std::string stream(1024, '\0');
    unsigned int size = static_cast<unsigned int>(stream.size());
    ASSERT_EQ(BZ2_bzBuffToBuffCompress(stream.data(), &size, zeros.data(), static_cast<unsigned int>(zeros.size()), 9, 0, 0),
              BZ_OK);
    stream.resize(size);
    std::ofstream f(path, std::ios::binary);
    for (int i = 0; i < 257; ++i) f << stream;
  }
  try {
    io::read_point_cloud(path);
    ADD_FAILURE() << "a .bz2 beyond the decompressed-size limit was read";
  } catch (const io::FormatError& e) {
    EXPECT_THAT(e.what(), HasSubstr("max_bytes"));
    EXPECT_THAT(e.what(), HasSubstr(path));
  }
}

TEST(InputPolicy, FiniteDoublesBeyondTheCoordinateLimitAreRefusedByEveryCloudReader) {
  // 1e300 is a finite double that used to become a +inf float coordinate.
  const std::string ascii_f8 = "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                               "POINTS 1\nDATA ascii\n1e300 0 0\n";
  EXPECT_THROW(io::parse_point_cloud(ascii_f8, io::CloudFormat::Pcd, "f8.pcd"), io::FormatError);
  std::string binary_f8 = "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                          "POINTS 1\nDATA binary\n";
  const double xyz[3] = {0.0, 1e300, 0.0};
  binary_f8.append(reinterpret_cast<const char*>(xyz), sizeof xyz);
  EXPECT_THROW(io::parse_point_cloud(binary_f8, io::CloudFormat::Pcd, "f8b.pcd"), io::FormatError);
  const std::string ply = "ply\nformat ascii 1.0\nelement vertex 1\nproperty double x\nproperty double y\n"
                          "property double z\nend_header\n0 0 1e300\n";
  EXPECT_THROW(io::parse_point_cloud(ply, io::CloudFormat::Ply, "f8.ply"), io::FormatError);
  EXPECT_THROW(io::parse_point_cloud("1e300 0 0\n", io::CloudFormat::Xyz, "big.xyz"), io::FormatError);
  // 1e7 m (the limit) itself is accepted.
  EXPECT_EQ(io::parse_point_cloud("1e7 0 0\n", io::CloudFormat::Xyz, "edge.xyz").points(0, 0), 1e7f);
}

TEST(InputPolicy, MeshVerticesBeyondTheCoordinateLimitAreRefused) {
  // Embree asserts (and aborts) on coordinates this far out.
  EXPECT_THROW(sim::parse_obj("v 1e30 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n", "far.obj"), io::FormatError);
  const std::string ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
                          "property double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                          "0 0 0\n1 0 0\n0 1e300 0\n3 0 1 2\n";
  EXPECT_THROW(sim::parse_ply_mesh(ply, "far.ply"), io::FormatError);
}

TEST(InputPolicy, PoseFileTranslationsBeyondTheCoordinateLimitAreRefused) {
  EXPECT_THROW(sim::parse_poses("0 1e300 0 0 0 0 0 1\n", "far.tum"), io::FormatError);
  EXPECT_THROW(sim::parse_poses("1 0 0 2e7 0 1 0 0 0 0 1 0\n", "far.kitti"), io::FormatError);
}

TEST(InputPolicy, PlyListLengthOfOneE300IsReportedWithoutAnOverflowingCast) {
  // The error message cast 1e300 to long long (UB; it printed -9223372036854775808).
  const std::string ply = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                          "property float z\nproperty list uint float extra\nend_header\n0 0 0 1e300 1\n";
  try {
    io::parse_point_cloud(ply, io::CloudFormat::Ply, "list.ply");
    ADD_FAILURE() << "accepted a list length of 1e300";
  } catch (const io::FormatError& e) {
    EXPECT_THAT(e.what(), Not(HasSubstr("-9223372036854775808")));
    EXPECT_THAT(e.what(), HasSubstr("uint"));  // 1e300 is not a uint32 count
  }
}

TEST(InputPolicy, ErrorMessagesQuoteBinaryBytesPrintably) {
  const std::string pcd = std::string("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE \x01\xff\x1b[2J F F\n");
  try {
    io::parse_point_cloud(pcd, io::CloudFormat::Pcd, "bin.pcd");
    ADD_FAILURE() << "accepted a binary TYPE";
  } catch (const io::FormatError& e) {
    const std::string what = e.what();
    for (const char c : what) EXPECT_TRUE(c >= 0x20 && c < 0x7f) << "raw byte " << int(static_cast<unsigned char>(c));
    EXPECT_THAT(what, HasSubstr("\\x01\\xff\\x1b[2J"));
  }
  try {
    io::parse_point_cloud(std::string("1 2 \x7f\x80\n"), io::CloudFormat::Xyz, "bin.xyz");
    ADD_FAILURE() << "accepted a binary coordinate";
  } catch (const io::FormatError& e) {
    EXPECT_THAT(e.what(), HasSubstr("\\x7f\\x80"));
  }
}

/// A valid keyframe message with `m` occupied components of weight 1/m, for patching.
std::vector<std::uint8_t> keyframe_message(std::uint32_t m) {
  Keyframe k;
  k.occupied.support = 1000;
  for (std::uint32_t i = 0; i < m; ++i) {
    GaussianComponent c{{1, 0, 0, 1, 0, 1}, {static_cast<float>(i), 0, 0}, 1.0f / static_cast<float>(m)};
    k.occupied.components.push_back(c);
  }
  return link::encode_keyframe(k);
}

void reseal(std::vector<std::uint8_t>& msg) {
  const std::uint32_t crc = link::crc32c(std::span<const std::uint8_t>(msg.data(), msg.size() - 4));
  std::memcpy(msg.data() + msg.size() - 4, &crc, 4);
}

constexpr std::size_t kSupportOffset = 12 + 8 + 8 + 56;  // header, id, t, pose

TEST(InputPolicy, LinkKeyframeWeightsMustSumToOneLikeTheJsonReader) {
  auto msg = keyframe_message(100);
  for (std::size_t m = 0; m < 100; ++m) {
    const float one = 1.0f;
    std::memcpy(msg.data() + 112 - 4 + 40 * m + 36, &one, 4);  // weight: the 10th float of component m
  }
  reseal(msg);
  try {
    link::decode_keyframe(msg);
    ADD_FAILURE() << "decoded weights that sum to 100";
  } catch (const link::LinkError& e) {
    EXPECT_EQ(e.code(), link::LinkError::Code::InvalidContent);
    EXPECT_THAT(e.what(), HasSubstr("sum"));
  }
  Keyframe k;
  k.occupied.support = 10;
  k.occupied.components.assign(100, GaussianComponent{{1, 0, 0, 1, 0, 1}, {0, 0, 0}, 1.0f});
  EXPECT_THROW(link::encode_keyframe(k), link::LinkError);
  EXPECT_THROW(mapping::keyframe_from_json(mapping::keyframe_to_json(k)), mapping::GmmJsonError);
}

TEST(InputPolicy, KeyframeSupportAboveThePointLimitIsRefusedByBothFormats) {
  // A 152-byte keyframe claiming 2e9 points made `gmmx reconstruct` draw and trace 2e9 samples.
  auto msg = keyframe_message(1);
  const std::uint64_t support = 2000000000;
  std::memcpy(msg.data() + kSupportOffset, &support, 8);
  reseal(msg);
  try {
    link::decode_keyframe(msg);
    ADD_FAILURE() << "decoded a support of 2e9";
  } catch (const link::LinkError& e) {
    EXPECT_EQ(e.code(), link::LinkError::Code::InvalidContent);
    EXPECT_THAT(e.what(), HasSubstr("support"));
  }
  Keyframe k;
  k.occupied.support = support;
  k.occupied.components.push_back(GaussianComponent{{1, 0, 0, 1, 0, 1}, {0, 0, 0}, 1.0f});
  EXPECT_THROW(mapping::keyframe_from_json(mapping::keyframe_to_json(k)), mapping::GmmJsonError);
  // Components without support are as inconsistent in the link format as in JSON.
  k.occupied.support = 0;
  EXPECT_THROW(link::encode_keyframe(k), link::LinkError);
}

/// Sets the process-wide limits for one test and restores the defaults after it.
class ScopedLimits {
 public:
  explicit ScopedLimits(const io::InputLimits& l) { io::set_input_limits(l); }
  ~ScopedLimits() { io::set_input_limits(io::InputLimits{}); }
};

TEST(InputPolicy, TheLimitsAreConfigurableAndEveryReaderUsesThem) {
  io::InputLimits l;
  l.max_points = 2;
  l.max_components = 1;
  l.max_coordinate_m = 10.0;
  const ScopedLimits scoped(l);
  const std::string three = "0 0 0\n1 1 1\n2 2 2\n";
  EXPECT_THROW(io::parse_point_cloud(three, io::CloudFormat::Xyz, "three.xyz"), io::FormatError);
  EXPECT_EQ(io::parse_point_cloud("0 0 0\n1 1 1\n", io::CloudFormat::Xyz, "two.xyz").points.cols(), 2);
  EXPECT_THROW(io::parse_point_cloud(std::string(48, '\0'), io::CloudFormat::KittiBin, "three.bin"), io::FormatError);
  EXPECT_THROW(io::parse_point_cloud("11 0 0\n", io::CloudFormat::Xyz, "far.xyz"), io::FormatError);
  EXPECT_THROW(sim::parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "three.obj"), io::FormatError);
  // Two components are one more than max_components, in both keyframe formats.
  Keyframe k;
  k.occupied.support = 2;
  k.occupied.components.assign(2, GaussianComponent{{1, 0, 0, 1, 0, 1}, {0, 0, 0}, 0.5f});
  EXPECT_THROW(link::encode_keyframe(k), link::LinkError);
  EXPECT_THROW(mapping::keyframe_from_json(mapping::keyframe_to_json(k)), mapping::GmmJsonError);
  io::InputLimits bad;
  bad.max_points = 0;
  EXPECT_THROW(io::set_input_limits(bad), std::invalid_argument);
}

TEST(InputPolicy, PrintableEscapesEveryByteOutsidePrintableAsciiAndCutsLongTokens) {
  EXPECT_EQ(io::printable("abc"), "abc");
  EXPECT_EQ(io::printable(std::string("a\0b\n\\", 5)), "a\\x00b\\x0a\\x5c");
  EXPECT_EQ(io::printable(std::string(50, 'x')), std::string(40, 'x') + "...");
}

TEST(InputPolicy, ReconstructionThinsARequestAboveMaxSamplesByOneFactor) {
  // Two keyframes claiming the largest support the policy allows: 2 x 2^24 samples requested.
  rt::Runtime runtime(rt::RuntimeOptions{rt::BackendChoice::Cpu, -1, 0, false, true});
  GmmMap map;
  for (std::uint64_t id = 0; id < 2; ++id) {
    Keyframe k;
    k.id = id;
    k.occupied.support = io::input_limits().max_points;
    k.occupied.components = {GaussianComponent{{0.01f, 0, 0, 0.01f, 0, 0.01f}, {1, 0, 0}, 0.25f},
                             GaussianComponent{{0.01f, 0, 0, 0.01f, 0, 0.01f}, {0, 1, 0}, 0.75f}};
    map.add(k);
  }
  Box box;
  box.min = {-2, -2, -2};
  box.max = {2, 2, 2};
  LocalGridConfig gc;
  gc.size_m = box.size();
  LocalGrid grid = LocalGrid::covering(box, gc);
  ReconstructionOptions o;
  o.max_samples = 10000;
  const ReconstructionStats st = reconstruct_region(runtime, map, grid, o);
  const double requested = 2.0 * static_cast<double>(io::input_limits().max_points);
  EXPECT_DOUBLE_EQ(st.thinning, 10000.0 / requested);
  // Each mixture rounds its thinned share (5000) on its own: the total is max_samples exactly here.
  EXPECT_EQ(st.samples_occupied, 10000u);
  EXPECT_EQ(st.samples_free, 0u);
  // Below the cap nothing is thinned.
  o.max_samples = std::size_t{1} << 26;
  LocalGrid small = LocalGrid::covering(box, gc);
  Keyframe k;
  k.occupied.support = 1000;
  k.occupied.components = {GaussianComponent{{0.01f, 0, 0, 0.01f, 0, 0.01f}, {1, 0, 0}, 1.0f}};
  const ReconstructionStats one = insert_keyframe(runtime, k, small, o);
  EXPECT_EQ(one.thinning, 1.0);
  EXPECT_EQ(one.samples_occupied, 1000u);
}

}  // namespace
}  // namespace gmmx
