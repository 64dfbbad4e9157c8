// File sources: scan directories and list files with KITTI and TUM pose files, round trips of the
// pose writers, and malformed input (each error names the file, the line and the problem).
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "pipeline/sim/file_source.h"
#include "support/test_support.h"

namespace gmmx::sim {
namespace {

using test::expect_format_error;

std::string write(const std::string& path, const std::string& data) {
  std::ofstream(path, std::ios::binary) << data;
  return path;
}

/// Largest entry difference of two poses (plain loops: Eigen's AVX-512 reductions over 4x4 trip
/// GCC 12's -Wmaybe-uninitialized).
double pose_diff(const Pose& a, const Pose& b) {
  double d = 0.0;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) d = std::max(d, std::abs(a.matrix()(r, c) - b.matrix()(r, c)));
  return d;
}

std::vector<StampedPose> some_poses(int n) {
  std::vector<StampedPose> p;
  for (int i = 0; i < n; ++i) {
    StampedPose s;
    s.t_s = 0.1 * i + 1000.0;
    s.T_W_S.linear() = (Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d::UnitZ()) *
                        Eigen::AngleAxisd(0.1 * i - 0.05, Eigen::Vector3d(1, 2, 3).normalized()))
                           .toRotationMatrix();
    s.T_W_S.translation() << 1.5 * i, -2.0 + i, 0.25 * i;
    p.push_back(s);
  }
  return p;
}

io::PointCloud cloud(int n, float offset) {
  io::PointCloud c;
  c.points.resize(3, n);
  for (int i = 0; i < n; ++i) c.points.col(i) << offset + float(i), 2.0f * float(i), -1.0f;
  return c;
}

TEST(Poses, FormatNamesParse) {
  EXPECT_EQ(parse_pose_format("auto"), PoseFormat::Auto);
  EXPECT_EQ(parse_pose_format("kitti"), PoseFormat::Kitti);
  EXPECT_EQ(parse_pose_format("tum"), PoseFormat::Tum);
  EXPECT_THROW(parse_pose_format("KITTI"), std::invalid_argument);
  EXPECT_THROW(parse_pose_format("euroc"), std::invalid_argument);
}

TEST(Poses, KittiAndTumRoundTrip) {
  const std::string d = test::temp_dir("poses_rt");
  const auto poses = some_poses(5);
  for (auto fmt : {PoseFormat::Kitti, PoseFormat::Tum}) {
    const std::string p = d + (fmt == PoseFormat::Kitti ? "/k.txt" : "/t.txt");
    write_poses(p, poses, fmt);
    const auto back = read_poses(p);  // auto-detected
    ASSERT_EQ(back.size(), poses.size());
    for (std::size_t i = 0; i < poses.size(); ++i) {
      EXPECT_LT(pose_diff(back[i].T_W_S, poses[i].T_W_S), 1e-12) << i;
      // KITTI: no times in the file, k / 10 Hz; TUM: the stored time.
      EXPECT_DOUBLE_EQ(back[i].t_s, fmt == PoseFormat::Kitti ? 0.1 * double(i) : poses[i].t_s);
    }
  }
  // KITTI with times.txt.
  write(d + "/times.txt", "0.0\n0.5\n1.0\n1.5\n2.25\n");
  PoseFileOptions o;
  o.times_path = d + "/times.txt";
  const auto timed = read_poses(d + "/k.txt", o);
  EXPECT_DOUBLE_EQ(timed[4].t_s, 2.25);
}

TEST(Poses, MalformedLinesNameFileLineAndProblem) {
  const std::string d = test::temp_dir("poses_bad");
  const std::string id = "1 0 0 0 0 1 0 0 0 0 1 0\n";
  struct Case {
    std::string body, needle;
  };
  const Case cases[] = {
      {id + "1 0 0 0 0 1 0 0 0 0 1\n", "line 2: 11 numbers, expected 12"},
      {"# header\n1 2 3\n", "line 2: 3 numbers; expected 12 (KITTI"},
      {id + "1 0 0 0 0 1 0 x 0 0 1 0\n", "line 2: field 8 'x' is not a finite number"},
      {id + "1 0 0 0 0 1 0 0 0 0 1 nan\n", "field 12 'nan' is not a finite number"},
      {"2 0 0 0 0 1 0 0 0 0 1 0\n", "line 1: the 3x3 block is not a rotation"},
      {"-1 0 0 0 0 1 0 0 0 0 1 0\n", "not a rotation"},  // a reflection
      {"0.0 1 2 3 0 0 0 1\n1.0 1 2 3 0 0 0 0\n", "line 2: quaternion norm 0.000000 is not 1"},
      {"1.0 1 2 3 0 0 0 1\n0.5 1 2 3 0 0 0 1\n", "line 2: time 0.500000 is before the previous line's 1.000000"},
      {"# only comments\n\n", "no poses"},
  };
  int k = 0;
  for (const auto& c : cases) {
    const std::string p = write(d + "/bad" + std::to_string(k++) + ".txt", c.body);
    expect_format_error([&] { read_poses(p); }, p, c.needle);
  }
  PoseFileOptions o;
  o.format = PoseFormat::Tum;
  const std::string p = write(d + "/forced.txt", id);
  expect_format_error([&] { read_poses(p, o); }, p, "line 1: 12 numbers, expected 8 (TUM");
  o = PoseFileOptions{};
  o.times_path = write(d + "/times.txt", "0\n1\n");
  expect_format_error([&] { read_poses(p, o); }, "times.txt", "2 times for 1 poses");
  expect_format_error([&] { read_poses(d + "/absent.txt"); }, "absent.txt", "cannot open");
}

TEST(FileSource, DirectoryOfMixedFormatsWithTumPoses) {
  const std::string d = test::temp_dir("filesrc_dir");
  std::filesystem::create_directory(d + "/scans");
  io::write_point_cloud(d + "/scans/000000.pcd", cloud(10, 0.0f));
  io::write_point_cloud(d + "/scans/000001.ply", cloud(20, 100.0f));
  io::write_point_cloud(d + "/scans/000002.bin", cloud(30, 200.0f));
  io::write_point_cloud(d + "/scans/000003.xyz.bz2", cloud(40, 300.0f));
  write(d + "/scans/README", "not a scan: ignored");
  const auto poses = some_poses(4);
  write_poses(d + "/poses.tum", poses, PoseFormat::Tum);
  FileSource src(d + "/scans", d + "/poses.tum");
  ASSERT_EQ(src.size(), 4u);
  for (int k = 0; k < 4; ++k) {
    auto f = src.next();
    ASSERT_TRUE(f.has_value());
    EXPECT_EQ(f->sequence, std::uint64_t(k));
    EXPECT_EQ(f->points.cols(), 10 * (k + 1));
    EXPECT_EQ(f->points(0, 0), 100.0f * float(k));
    EXPECT_DOUBLE_EQ(f->t, poses[std::size_t(k)].t_s);
    EXPECT_LT(pose_diff(f->T_W_S, poses[std::size_t(k)].T_W_S), 1e-12);
    EXPECT_EQ(f->no_return_dirs.cols(), 0);
  }
  EXPECT_FALSE(src.next().has_value());
  // One pose too many.
  write_poses(d + "/five.tum", some_poses(5), PoseFormat::Tum);
  expect_format_error([&] { FileSource(d + "/scans", d + "/five.tum"); }, "five.tum", "5 poses for 4 scans");
}

TEST(FileSource, ListFileWithKittiPoses) {
  const std::string d = test::temp_dir("filesrc_list");
  std::filesystem::create_directory(d + "/sub");
  io::write_point_cloud(d + "/sub/b.pcd", cloud(3, 1.0f));
  io::write_point_cloud(d + "/a.bin", cloud(4, 2.0f));
  write(d + "/list.txt", "# scans\nsub/b.pcd\n\n  " + d + "/a.bin  \n");
  write_poses(d + "/poses.txt", some_poses(2), PoseFormat::Kitti);
  FileSource src(d + "/list.txt", d + "/poses.txt");
  EXPECT_EQ(src.next()->points.cols(), 3);
  EXPECT_EQ(src.next()->points.cols(), 4);
  write(d + "/missing.txt", "sub/b.pcd\nsub/nope.pcd\n");
  expect_format_error([&] { list_scans(d + "/missing.txt"); }, "missing.txt", "line 2: '");
  write(d + "/wrongext.txt", "sub/b.pcd\nnotes.doc\n");
  expect_format_error([&] { list_scans(d + "/wrongext.txt"); }, "wrongext.txt", "line 2: 'notes.doc' is not a point cloud");
  std::filesystem::create_directory(d + "/empty");
  expect_format_error([&] { list_scans(d + "/empty"); }, "empty", "no point cloud files");
  // A corrupt scan is reported when it is read, naming the scan.
  write(d + "/sub/b.pcd", "VERSION 0.7\nFIELDS x y z\n");
  FileSource bad(d + "/list.txt", d + "/poses.txt");
  expect_format_error([&] { bad.next(); }, "b.pcd", "no DATA line");
}

TEST(FileSource, RealVelodyneScansWithTheirRelativePose) {
  GMMX_SHARED_DATA_OR_SKIP(a, "velodyne-hdl32/251370668.pcd");
  GMMX_SHARED_DATA_OR_SKIP(b, "velodyne-hdl32/251371071.pcd");
  const std::string d = test::temp_dir("filesrc_velo");
  write(d + "/list.txt", a + "\n" + b + "\n");
  write(d + "/poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0.5 0 1 0 0 0 0 1 0\n");
  FileSource src(d + "/list.txt", d + "/poses.txt");
  EXPECT_EQ(src.next()->points.cols(), 69088);
  const auto f = src.next();
  EXPECT_EQ(f->points.cols(), 69792);
  EXPECT_DOUBLE_EQ(f->T_W_S.translation().x(), 0.5);
  EXPECT_DOUBLE_EQ(f->t, 0.1);
}

}  // namespace
}  // namespace gmmx::sim
