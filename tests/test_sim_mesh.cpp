// Mesh readers and writers (OBJ, PLY), malformed files, the box mesh, and the worlds.
#include <cmath>
#include <cstdlib>
#include <fstream>

#include <gtest/gtest.h>

#include "pipeline/sim/mesh.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/world.h"
#include "support/test_support.h"

namespace gmmx::sim {
namespace {

using test::expect_format_error;

std::string dir() {
  static const std::string d = test::temp_dir("sim_mesh");
  return d;
}

std::string write(const std::string& name, const std::string& data) {
  const std::string p = dir() + "/" + name;
  std::ofstream(p, std::ios::binary) << data;
  return p;
}

TEST(Obj, FaceFormsNegativeIndicesAndPolygons) {
  const std::string p = write("forms.obj",
                              "# a quad, a pentagon and a triangle\n"
                              "mtllib x.mtl\no thing\ng group\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                              "vt 0 0\nvt 1 0\nvn 0 0 1\ns off\nusemtl m\n"
                              "f 1/1/1 2/2/1 3//1 4\n"
                              "v 2 0 0 1.0\nv 3 0 0\nv 3 1 0\nv 2.5 2 0\nv 2 1 0\n"
                              "f -5 -4 -3 -2 -1\n"
                              "f 1 -1 2 # trailing comment\n"
                              "l 1 2\n");
  const TriangleMesh m = read_mesh(p);
  EXPECT_EQ(m.num_vertices(), 9u);
  // quad -> 2, pentagon -> 3, triangle -> 1 (fan triangulation)
  ASSERT_EQ(m.num_triangles(), 6u);
  EXPECT_EQ(m.triangles.col(0), (Eigen::Matrix<std::uint32_t, 3, 1>(0, 1, 2)));
  EXPECT_EQ(m.triangles.col(1), (Eigen::Matrix<std::uint32_t, 3, 1>(0, 2, 3)));
  EXPECT_EQ(m.triangles.col(2), (Eigen::Matrix<std::uint32_t, 3, 1>(4, 5, 6)));
  EXPECT_EQ(m.triangles.col(4), (Eigen::Matrix<std::uint32_t, 3, 1>(4, 7, 8)));
  EXPECT_EQ(m.triangles.col(5), (Eigen::Matrix<std::uint32_t, 3, 1>(0, 8, 1)));
  // Area: unit quad 1 + pentagon (1x1 square + triangle 1 x 1 / 2) = 1.5 + triangle (0,0)(2,1)(1,0) 0.5.
  EXPECT_NEAR(m.area(), 1.0 + 1.5 + 0.5, 1e-6);
}

TEST(Obj, MalformedFilesNameFileAndLine) {
  struct Case {
    std::string body, needle;
  };
  const Case cases[] = {
      {"v 0 0 0\nv 1 0 0\nf 1 2\n", "line 3: a face needs at least 3 corners"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4: face index 4 refers to a vertex not defined (3 so far)"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "line 4: face index 0"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n", "face index -4 refers to a vertex not defined"},
      {"v 0 0\n", "line 1: a vertex needs 3 coordinates"},
      {"v 0 zero 0\n", "line 1: 'zero' is not a number"},
      {"v 0 nan 0\n", "line 1: non-finite vertex coordinate"},
      {"v 0 0 0\nbogus 1 2\n", "line 2: unknown OBJ keyword 'bogus'"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/x 2 3/\n", "bad face corner '1/x'"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/2/3/4 2 3\n", "more than v/vt/vn"},
  };
  int k = 0;
  for (const auto& c : cases) {
    const std::string p = write("bad" + std::to_string(k++) + ".obj", c.body);
    expect_format_error([&] { read_mesh(p); }, p, c.needle);
  }
  expect_format_error([&] { read_mesh(dir() + "/nope.obj"); }, "nope.obj", "cannot open");
  expect_format_error([&] { read_mesh(dir() + "/mesh.stl"); }, "mesh.stl", "unknown mesh extension");
}

TEST(Mesh, RoundTripObjAndPlyEncodings) {
  TriangleMesh m = box_mesh(Eigen::Vector3f(-1.25f, 0.1f, 3.0f), Eigen::Vector3f(2.0f, 5.5f, 3.3f));
  m.append(box_mesh(Eigen::Vector3f(10, 10, 10), Eigen::Vector3f(11.0f, 10.1f, 12.7f)));
  ASSERT_EQ(m.non_manifold_edges(), 0u);
  const std::string obj = dir() + "/rt.obj";
  write_obj(obj, m);
  EXPECT_EQ(read_mesh(obj).hash(), m.hash());
  for (auto enc : {io::PlyEncoding::Ascii, io::PlyEncoding::BinaryLittleEndian, io::PlyEncoding::BinaryBigEndian}) {
    const std::string ply = dir() + "/rt" + std::to_string(static_cast<int>(enc)) + ".ply";
    write_ply_mesh(ply, m, enc);
    EXPECT_EQ(read_mesh(ply).hash(), m.hash()) << ply;
  }
}

TEST(Mesh, PlyPolygonsOtherPropertiesAndCorruptions) {
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
                           "property float z\nproperty uchar red\nelement face 2\n"
                           "property list uchar int vertex_indices\nproperty float quality\nend_header\n";
  const std::string verts = "0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n0.5 0.5 1 5\n";
  const TriangleMesh m = read_mesh(write("poly.ply", head + verts + "4 0 1 2 3 0.5\n3 0 1 4 1\n"));
  ASSERT_EQ(m.num_triangles(), 3u);
  EXPECT_EQ(m.triangles.col(2), (Eigen::Matrix<std::uint32_t, 3, 1>(0, 1, 4)));
  const std::string bad_index = write("badidx.ply", head + verts + "4 0 1 2 7 0.5\n3 0 1 4 1\n");
  expect_format_error([&] { read_mesh(bad_index); }, bad_index, "face 0 uses vertex index 7");
  const std::string two = write("two.ply", head + verts + "2 0 1 0.5\n3 0 1 4 1\n");
  expect_format_error([&] { read_mesh(two); }, two, "face 0 has fewer than 3 vertices");
  const std::string trunc = write("trunc.ply", head + verts + "4 0 1 2 3 0.5\n");
  expect_format_error([&] { read_mesh(trunc); }, trunc, "data ends early: element face declares 2 rows");
}

TEST(Mesh, ValidateCatchesBadIndicesAndNonFinite) {
  TriangleMesh m = box_mesh(Eigen::Vector3f::Zero(), Eigen::Vector3f::Ones());
  m.vertices(1, 2) = std::nanf("");
  EXPECT_THROW(m.validate("m"), io::FormatError);
  EXPECT_THROW(write_obj(dir() + "/nan.obj", m), io::FormatError);
}

TEST(Mesh, BoxMeshIsClosedAndOutwardFacing) {
  const TriangleMesh m = box_mesh(Eigen::Vector3f(1, 2, 3), Eigen::Vector3f(4, 6, 8));
  EXPECT_EQ(m.non_manifold_edges(), 0u);
  EXPECT_NEAR(m.area(), 2.0 * (3 * 4 + 3 * 5 + 4 * 5), 1e-9);
  const Eigen::Vector3f c(2.5f, 4.0f, 5.5f);
  for (Eigen::Index t = 0; t < m.triangles.cols(); ++t) {
    const Eigen::Vector3f a = m.vertices.col(m.triangles(0, t)), b = m.vertices.col(m.triangles(1, t)),
                          d = m.vertices.col(m.triangles(2, t));
    EXPECT_GT((b - a).cross(d - a).dot((a + b + d) / 3.0f - c), 0.0f) << t;
  }
}

TEST(World, BuiltinsAndPaths) {
  const auto worlds = builtin_worlds();
  ASSERT_GE(worlds.size(), 3u);
  EXPECT_EQ(worlds[0].name, "cave");
  const World room = load_world("box-room");
  EXPECT_EQ(room.mesh.non_manifold_edges(), 0u);
  ASSERT_EQ(room.starts.size(), 3u);
  const RayCaster rc(room.mesh);
  for (const auto& s : room.starts) {
    EXPECT_TRUE(room.bounds.contains(s.position_m.cast<float>()));
    EXPECT_GT(rc.closest_distance(s.position_m.cast<float>()), 1.0f) << s.name;
  }
  EXPECT_THROW(load_world("no-such-world"), std::invalid_argument);
  // A mesh path with a sidecar declaring bounds and starts.
  const std::string obj = dir() + "/room.obj";
  write_obj(obj, room.mesh);
  std::ofstream(obj + ".world.json") << R"({"bounds": {"min": [0, 0, 0], "max": [12, 8, 3]},
      "starts": [{"name": "a", "position": [2, 2, 1.5], "yaw_deg": 90}]})";
  const World w = load_world(obj);
  EXPECT_EQ(w.mesh.hash(), room.mesh.hash());
  ASSERT_EQ(w.starts.size(), 1u);
  EXPECT_NEAR(w.starts[0].yaw_rad, M_PI / 2, 1e-12);
  EXPECT_EQ(w.bounds.max, Eigen::Vector3f(12, 8, 3));
  std::ofstream(obj + ".world.json") << R"({"bounds": {"min": [0, 0], "max": [12, 8, 3]}})";
  expect_format_error([&] { load_world(obj); }, obj + ".world.json", "bounds.min must be an array of 3 numbers");
  std::ofstream(obj + ".world.json") << "{not json";
  expect_format_error([&] { load_world(obj); }, obj + ".world.json", "not valid JSON");
}

class SubtWorlds : public ::testing::TestWithParam<const char*> {};
INSTANTIATE_TEST_SUITE_P(Names, SubtWorlds, ::testing::Values("subt", "subt-west"));

TEST_P(SubtWorlds, StartsAreInsideTunnels) {
  GMMX_SHARED_DATA_OR_SKIP(path, "subt-cave/cave_world.obj");
  const std::string data_dir = path.substr(0, path.size() - std::string("subt-cave/cave_world.obj").size());
  setenv("GMMX_DATA_DIR", data_dir.c_str(), 1);
  const World w = load_world(GetParam());
  EXPECT_EQ(w.name, GetParam());
  EXPECT_EQ(w.mesh.num_vertices(), 14065u);  // ../shared/data/README.md
  EXPECT_EQ(w.mesh.num_triangles(), 25175u);
  const Box b = w.mesh.bounds();
  EXPECT_NEAR(b.min.x(), 10.0f, 0.1f);
  EXPECT_NEAR(b.max.x(), 410.0f, 0.1f);
  const RayCaster rc(w.mesh);
  ASSERT_EQ(w.starts.size(), 3u);
  for (const auto& s : w.starts) {
    const Eigen::Vector3f p = s.position_m.cast<float>();
    EXPECT_TRUE(w.bounds.contains(p)) << s.name;
    EXPECT_GT(rc.closest_distance(p), 2.0f) << s.name;
    // Enclosed: walls, floor and ceiling within 60 m in all six axis directions (the chambers are
    // long along x).
    for (int k = 0; k < 3; ++k)
      for (float sign : {-1.0f, 1.0f}) {
        EXPECT_LT(rc.intersect(p, sign * Eigen::Vector3f::Unit(k), 0.0f, 60.0f), 60.0f) << s.name << " axis " << k;
      }
  }
}

}  // namespace
}  // namespace gmmx::sim
