// The sparse reachable-volume flood fill (pipeline/sim/reachable.h) against the dense
// MeshVoxels::fill_free (pipeline/sim/ground_truth.h) on box-room and the procedural cave (the same
// free cells), against the analytic cell count of box-room, the cache round trip and its refusal of
// corrupt, truncated and mismatching files, and bad input.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "pipeline/map/block_grid.h"
#include "pipeline/sim/ground_truth.h"
#include "pipeline/sim/reachable.h"
#include "pipeline/sim/world.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx::sim {
namespace {

rt::Runtime runtime_with(int threads) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = threads;
  return rt::Runtime(o);
}

/// The dense reference on the same lattice: a MeshVoxels box whose min corner is the bounds' min
/// key, flood-filled from the start; every Free cell must be in the sparse set and vice versa.
void expect_same_as_dense(const TriangleMesh& mesh, const ReachableQuery& q, const Reachable& r) {
  const Eigen::Vector3i lo = lattice_key(q.bounds.min, q.resolution_m);
  Eigen::Vector3i hi;
  for (int a = 0; a < 3; ++a) hi[a] = static_cast<int>(std::ceil(static_cast<double>(q.bounds.max[a]) / static_cast<double>(q.resolution_m)));
  Box box;
  box.min = q.resolution_m * lo.cast<float>();
  // The max corner half a cell short of the last lattice plane, so that MeshVoxels' float
  // ceil(size / resolution) gives exactly hi - lo cells.
  box.max = q.resolution_m * (hi.cast<float>() - Eigen::Vector3f::Constant(0.5f));
  MeshVoxels dense(mesh, box, q.resolution_m);
  ASSERT_EQ(dense.spec().dims, hi - lo);
  const std::size_t free = dense.fill_free({q.start_m});
  EXPECT_EQ(r.cell_count, free);
  EXPECT_EQ(r.cells.count(), free);
  std::size_t missing = 0;
  const GridSpec& s = dense.spec();
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x) {
        const bool f = dense.at(s.linear(x, y, z)) == CellClass::Free;
        if (f != r.cells.contains(lo + Eigen::Vector3i(x, y, z))) {
          ++missing;
          ADD_FAILURE() << "cell " << (lo + Eigen::Vector3i(x, y, z)).transpose() << " dense free " << f;
        }
      }
  EXPECT_EQ(missing, 0u);
  EXPECT_DOUBLE_EQ(r.volume_m3, static_cast<double>(free) * std::pow(static_cast<double>(q.resolution_m), 3));
}

TEST(Reachable, BoxRoomMatchesTheAnalyticCount) {
  rt::Runtime runtime = runtime_with(2);
  const World w = load_world("box-room");
  ReachableQuery q;
  q.start_m = w.starts[0].position_m.cast<float>();
  q.bounds = w.bounds;
  const Reachable r = compute_reachable(runtime, w.mesh, q);
  // Walls on lattice planes block the cell inside: x keys 1..58, y 1..38, z 1..13 are free; the
  // pillar [5.5, 6.5] x [3.5, 4.5] blocks x keys 27..32 by y keys 17..22 (its enclosed core too).
  EXPECT_EQ(r.cell_count, static_cast<std::size_t>((58 * 38 - 6 * 6) * 13));
  expect_same_as_dense(w.mesh, q, r);
}

TEST(Reachable, MatchesTheDenseFloodFillOffTheLattice) {
  // The room moved off the lattice planes, and a coarser lattice: the face cells come from the
  // overlap test itself, not from a plane's rounding.
  rt::Runtime runtime = runtime_with(2);
  World w = load_world("box-room");
  const Eigen::Vector3f shift(0.053f, 0.071f, 0.037f);
  w.mesh.vertices.colwise() += shift;
  for (const float res : {0.2f, 0.3f}) {
    ReachableQuery q;
    q.start_m = w.starts[1].position_m.cast<float>() + shift;
    q.bounds.min = w.bounds.min - Eigen::Vector3f::Constant(0.5f);
    q.bounds.max = w.bounds.max + Eigen::Vector3f::Constant(0.5f);
    q.resolution_m = res;
    const Reachable r = compute_reachable(runtime, w.mesh, q);
    EXPECT_GT(r.cell_count, 1000u);
    expect_same_as_dense(w.mesh, q, r);
  }
}

TEST(Reachable, CaveMatchesTheDenseFloodFillOnAnyThreadCount) {
  const World w = load_world("cave");
  ReachableQuery q;
  q.start_m = w.starts[0].position_m.cast<float>();
  q.bounds = w.bounds;
  rt::Runtime one = runtime_with(1), two = runtime_with(2);
  const Reachable r = compute_reachable(two, w.mesh, q);
  EXPECT_GT(r.cell_count, 100000u);
  expect_same_as_dense(w.mesh, q, r);
  const Reachable s = compute_reachable(one, w.mesh, q);
  EXPECT_TRUE(s.cells == r.cells);
  // Every start of the cave reaches the same connected space.
  for (const StartPose& st : w.starts) {
    ReachableQuery o = q;
    o.start_m = st.position_m.cast<float>();
    EXPECT_TRUE(compute_reachable(two, w.mesh, o).cells == r.cells) << st.name;
  }
}

TEST(Reachable, CacheRoundTripAndBadFilesAreRecomputed) {
  rt::Runtime runtime = runtime_with(2);
  const World w = load_world("box-room");
  ReachableQuery q;
  q.start_m = w.starts[0].position_m.cast<float>();
  q.bounds = w.bounds;
  const std::filesystem::path dir = test::temp_dir("reachable_cache");
  bool cached = true;
  const Reachable a = reachable_cached(runtime, w.mesh, q, dir, &cached);
  EXPECT_FALSE(cached);
  const std::filesystem::path file = reachable_cache_path(dir, w.mesh.hash(), q);
  ASSERT_TRUE(std::filesystem::exists(file));
  const Reachable b = reachable_cached(runtime, w.mesh, q, dir, &cached);
  EXPECT_TRUE(cached);
  EXPECT_TRUE(b.cells == a.cells);
  EXPECT_EQ(b.cell_count, a.cell_count);
  EXPECT_EQ(b.volume_m3, a.volume_m3);
  // No temporary file left behind.
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), std::filesystem::directory_iterator()), 1);

  auto read = [&] {
    std::ifstream in(file, std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  auto write = [&](const std::string& data) {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out << data;
  };
  const std::string good = read();
  std::string why;
  // A flipped bit in a block: the checksum refuses it; reachable_cached recomputes and rewrites.
  std::string bad = good;
  bad[bad.size() / 2] = static_cast<char>(bad[bad.size() / 2] ^ 0x10);
  write(bad);
  EXPECT_FALSE(load_reachable(file, w.mesh.hash(), q, &why).has_value());
  EXPECT_NE(why.find("corrupt"), std::string::npos) << why;
  testing::internal::CaptureStderr();
  const Reachable c = reachable_cached(runtime, w.mesh, q, dir, &cached);
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_FALSE(cached);
  EXPECT_NE(err.find("warning"), std::string::npos) << err;
  EXPECT_TRUE(c.cells == a.cells);
  EXPECT_EQ(read(), good);
  // Truncated, empty and foreign files.
  write(good.substr(0, good.size() - 100));
  EXPECT_FALSE(load_reachable(file, w.mesh.hash(), q, &why).has_value());
  write("");
  EXPECT_FALSE(load_reachable(file, w.mesh.hash(), q, &why).has_value());
  write("not a cache file at all, but long enough to hold a header and a checksum..............");
  EXPECT_FALSE(load_reachable(file, w.mesh.hash(), q, &why).has_value());
  EXPECT_NE(why.find("not a reachable-volume cache"), std::string::npos) << why;
  // A valid file for other inputs (another start, another mesh) is refused.
  write(good);
  ReachableQuery other = q;
  other.start_m.x() += 1.0f;
  EXPECT_FALSE(load_reachable(file, w.mesh.hash(), other, &why).has_value());
  EXPECT_NE(why.find("other inputs"), std::string::npos) << why;
  EXPECT_FALSE(load_reachable(file, w.mesh.hash() + 1, q, &why).has_value());
  EXPECT_NE(reachable_cache_path(dir, w.mesh.hash(), other), file);
  ASSERT_TRUE(load_reachable(file, w.mesh.hash(), q, &why).has_value()) << why;
  // A write that cannot succeed is reported, not thrown.
  std::string error;
  EXPECT_FALSE(save_reachable(file / "sub" / "x.bin", w.mesh.hash(), q, a, &error));
  EXPECT_NE(error.find("cannot write"), std::string::npos) << error;
}

TEST(Reachable, CacheDirectoryFromTheEnvironment) {
  const char* saved[3] = {std::getenv("GMMX_CACHE_DIR"), std::getenv("XDG_CACHE_HOME"), std::getenv("HOME")};
  const std::string keep[3] = {saved[0] ? saved[0] : "", saved[1] ? saved[1] : "", saved[2] ? saved[2] : ""};
  setenv("GMMX_CACHE_DIR", "/tmp/gmmx-a", 1);
  setenv("XDG_CACHE_HOME", "/tmp/xdg", 1);
  EXPECT_EQ(default_cache_dir(), std::filesystem::path("/tmp/gmmx-a"));
  unsetenv("GMMX_CACHE_DIR");
  EXPECT_EQ(default_cache_dir(), std::filesystem::path("/tmp/xdg/gmmx"));
  unsetenv("XDG_CACHE_HOME");
  setenv("HOME", "/home/someone", 1);
  EXPECT_EQ(default_cache_dir(), std::filesystem::path("/home/someone/.cache/gmmx"));
  const char* names[3] = {"GMMX_CACHE_DIR", "XDG_CACHE_HOME", "HOME"};
  for (int i = 0; i < 3; ++i) {
    if (saved[i]) setenv(names[i], keep[i].c_str(), 1);
    else unsetenv(names[i]);
  }
}

TEST(Reachable, BadInputAndMemoryCap) {
  rt::Runtime runtime = runtime_with(1);
  const World w = load_world("box-room");
  ReachableQuery q;
  q.start_m = w.starts[0].position_m.cast<float>();
  q.bounds = w.bounds;
  ReachableQuery bad = q;
  bad.start_m = Eigen::Vector3f(-3.0f, 2.0f, 1.0f);  // outside the bounds
  EXPECT_THROW(compute_reachable(runtime, w.mesh, bad), std::invalid_argument);
  bad = q;
  bad.start_m = Eigen::Vector3f(5.5f, 4.0f, 1.5f);  // on the pillar's face: a blocked cell
  EXPECT_THROW(compute_reachable(runtime, w.mesh, bad), std::invalid_argument);
  bad = q;
  bad.bounds = Box{};
  EXPECT_THROW(compute_reachable(runtime, w.mesh, bad), std::invalid_argument);
  bad = q;
  bad.resolution_m = -0.2f;
  EXPECT_THROW(compute_reachable(runtime, w.mesh, bad), std::invalid_argument);
  EXPECT_THROW(compute_reachable(runtime, w.mesh, q, 4096), std::length_error);
}

}  // namespace
}  // namespace gmmx::sim
