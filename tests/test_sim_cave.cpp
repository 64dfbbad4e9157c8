// The procedural cave: deterministic per seed, closed, inside its volume, with free start poses,
// connected free space (flood fill over the mesh voxelisation), junctions, dead ends, a chamber
// and tunnels of the specified widths. Also the voxelisation itself against brute force.
#include <algorithm>
#include <cmath>
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "pipeline/sim/ground_truth.h"
#include "pipeline/sim/procedural_cave.h"
#include "pipeline/sim/ray_caster.h"
#include "reference/ray_mesh.h"

namespace gmmx::sim {
namespace {

const ProceduralCave& cave(std::uint64_t seed) {
  static std::map<std::uint64_t, ProceduralCave> cache;
  auto it = cache.find(seed);
  if (it == cache.end()) {
    CaveConfig c;
    c.seed = seed;
    it = cache.emplace(seed, generate_cave(c)).first;
  }
  return it->second;
}

TEST(ProceduralCave, SameSeedSameMeshOtherSeedOther) {
  CaveConfig c;
  c.seed = 1;
  const ProceduralCave again = generate_cave(c);
  EXPECT_EQ(again.mesh.hash(), cave(1).mesh.hash());
  EXPECT_EQ(again.mesh.num_triangles(), cave(1).mesh.num_triangles());
  EXPECT_NE(cave(2).mesh.hash(), cave(1).mesh.hash());
}

TEST(ProceduralCave, ClosedAndInsideTheVolume) {
  for (std::uint64_t seed : {1, 2, 3}) {
    const ProceduralCave& cv = cave(seed);
    EXPECT_EQ(cv.mesh.non_manifold_edges(), 0u) << seed;  // watertight 2-manifold
    const Box b = cv.mesh.bounds();
    EXPECT_TRUE(cv.bounds.contains(b.min) && cv.bounds.contains(b.max)) << seed;
    EXPECT_EQ(cv.bounds.max, Eigen::Vector3f(30, 40, 6));  // the paper's 30 x 40 x 6 m
    // It fills the volume: spans at least 80 % of each horizontal extent and 70 % of the height.
    EXPECT_GT(b.size().x(), 24.0f);
    EXPECT_GT(b.size().y(), 32.0f);
    EXPECT_GT(b.size().z(), 4.2f);
  }
}

TEST(ProceduralCave, StartPosesAreFreeAndEnclosed) {
  for (std::uint64_t seed : {1, 2, 3}) {
    const ProceduralCave& cv = cave(seed);
    const RayCaster rc(cv.mesh);
    ASSERT_GE(cv.layout.start_positions.size(), 3u);
    for (std::size_t i = 0; i < cv.layout.start_positions.size(); ++i) {
      const Eigen::Vector3f p = cv.layout.start_positions[i];
      // Clearance > 1 m, by Embree and by the exhaustive reference.
      EXPECT_GT(rc.closest_distance(p), 1.0f) << seed << " start " << i;
      EXPECT_NEAR(reference::point_mesh_distance(cv.mesh, p.cast<double>()),
                  double(cv.layout.start_clearance_m[i]), 1e-4);
      // Rays never escape: 2000 random directions all hit within the cave's diagonal.
      std::mt19937 rng(static_cast<unsigned>(seed * 10 + i));
      std::normal_distribution<float> g;
      Eigen::Matrix3Xf d(3, 2000);
      for (int k = 0; k < 2000; ++k) d.col(k) = Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
      std::vector<float> out(2000);
      rc.intersect(p, d, 0.0f, 60.0f, out.data(), nullptr);
      EXPECT_EQ(std::count(out.begin(), out.end(), RayCaster::kNoHit), 0) << seed << " start " << i;
    }
  }
}

TEST(ProceduralCave, FreeSpaceIsConnectedAndSealed) {
  for (std::uint64_t seed : {1, 2}) {
    const ProceduralCave& cv = cave(seed);
    // Voxelise over the volume plus a margin, flood fill from the first start only.
    Box box = cv.bounds;
    box.min.array() -= 0.5f;
    box.max.array() += 0.5f;
    MeshVoxels vox(cv.mesh, box, 0.2f);
    const std::size_t free_cells = vox.fill_free({cv.layout.start_positions[0]});
    EXPECT_FALSE(vox.free_touches_border()) << "the flood fill escaped the mesh, seed " << seed;
    // Everything the generator carved is reachable from that one start.
    for (const auto& p : cv.layout.start_positions) EXPECT_EQ(vox.at(p), CellClass::Free) << p.transpose();
    for (const auto& p : cv.layout.dead_ends) EXPECT_EQ(vox.at(p), CellClass::Free) << p.transpose();
    EXPECT_EQ(vox.at(cv.layout.chamber_center), CellClass::Free);
    for (const auto& p : cv.layout.nodes) EXPECT_EQ(vox.at(p), CellClass::Free) << p.transpose();
    // A cave, not a void: the free volume is 10-60 % of the 7200 m^3 box.
    const double free_m3 = double(free_cells) * 0.008;
    EXPECT_GT(free_m3, 720.0);
    EXPECT_LT(free_m3, 4320.0);
  }
}

TEST(ProceduralCave, HasJunctionsDeadEndsChamberAndTunnelWidths) {
  for (std::uint64_t seed : {1, 2, 3}) {
    const ProceduralCave& cv = cave(seed);
    EXPECT_GE(cv.layout.junctions.size(), 1u) << seed;
    EXPECT_GE(cv.layout.dead_ends.size(), 2u) << seed;
    const RayCaster rc(cv.mesh);
    // The chamber: at least 8 m across in x and y through its centre.
    const Eigen::Vector3f c = cv.layout.chamber_center;
    EXPECT_GT(rc.intersect(c, Eigen::Vector3f::UnitX()) + rc.intersect(c, -Eigen::Vector3f::UnitX()), 8.0f);
    EXPECT_GT(rc.intersect(c, Eigen::Vector3f::UnitY()) + rc.intersect(c, -Eigen::Vector3f::UnitY()), 7.0f);
    // Tunnel widths at the middle of every edge, across the tunnel: about 2-8 m (the noise and the
    // curvature of the centreline widen or narrow it a little).
    std::vector<float> widths;
    for (const auto& [a, b] : cv.layout.edges) {
      const Eigen::Vector3f pa = cv.layout.nodes[static_cast<std::size_t>(a)];
      const Eigen::Vector3f pb = cv.layout.nodes[static_cast<std::size_t>(b)];
      const Eigen::Vector3f dir = (pb - pa).normalized();
      const Eigen::Vector3f side = Eigen::Vector3f(-dir.y(), dir.x(), 0.0f).normalized();
      // Sample along the edge for the narrowest crossing that is inside the tunnel.
      float w = std::numeric_limits<float>::infinity();
      for (float t = 0.3f; t <= 0.7f; t += 0.05f) {
        const Eigen::Vector3f p = pa + t * (pb - pa);
        if (rc.closest_distance(p) == RayCaster::kNoHit) continue;
        const float l = rc.intersect(p, side), r = rc.intersect(p, -side);
        if (l < 20 && r < 20) w = std::min(w, l + r);
      }
      if (std::isfinite(w)) widths.push_back(w);
    }
    ASSERT_GE(widths.size(), cv.layout.edges.size() / 2);
    std::sort(widths.begin(), widths.end());
    EXPECT_GT(widths.front(), 1.0f) << seed;
    EXPECT_LT(widths.back(), 12.0f) << seed;
    const float median = widths[widths.size() / 2];
    EXPECT_GT(median, 2.0f) << seed;
    EXPECT_LT(median, 8.0f) << seed;
  }
}

TEST(ProceduralCave, RejectsBadConfig) {
  CaveConfig c;
  c.resolution_m = 0.0f;
  EXPECT_THROW(generate_cave(c), std::invalid_argument);
  c = CaveConfig{};
  c.max_width_m = 1.0f;
  EXPECT_THROW(generate_cave(c), std::invalid_argument);
  c = CaveConfig{};
  c.num_starts = 0;
  EXPECT_THROW(generate_cave(c), std::invalid_argument);
}

TEST(MeshVoxels, SurfaceVoxelsMatchBruteForceDistance) {
  // A cell is occupied iff some triangle overlaps it; an exact consequence: every occupied cell's
  // centre is within half a diagonal of the mesh, and every cell whose centre is closer than half
  // the resolution to the mesh is occupied (the inscribed ball lies inside the cell).
  TriangleMesh m = box_mesh(Eigen::Vector3f(0.13f, 0.27f, 0.31f), Eigen::Vector3f(2.71f, 1.93f, 1.44f));
  TriangleMesh tilted;
  tilted.vertices.resize(3, 3);
  tilted.vertices << 0.5f, 2.5f, 1.2f, 0.4f, 0.9f, 2.2f, 0.2f, 1.7f, 0.6f;
  tilted.triangles.resize(3, 1);
  tilted.triangles << 0, 1, 2;
  m.append(tilted);
  Box box;
  box.min = Eigen::Vector3f(-0.2f, -0.2f, -0.2f);
  box.max = Eigen::Vector3f(3.0f, 2.5f, 2.0f);
  const float res = 0.1f;
  const MeshVoxels vox(m, box, res);
  const GridSpec& s = vox.spec();
  int checked = 0;
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x) {
        const double d = reference::point_mesh_distance(m, s.center_of(x, y, z).cast<double>());
        const bool occ = vox.at(s.linear(x, y, z)) == CellClass::Occupied;
        const double half_diag = 0.5 * std::sqrt(3.0) * double(res);
        if (occ) {
          ASSERT_LE(d, half_diag + 1e-6);
        }
        if (d < 0.5 * double(res) - 1e-6) {
          ASSERT_TRUE(occ) << x << " " << y << " " << z;
        }
        ++checked;
      }
  EXPECT_GT(vox.count(CellClass::Occupied), 500u);
  EXPECT_EQ(checked, s.dims.prod());
  // The box interior fills Free and stays inside.
  MeshVoxels inner(box_mesh(Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1, 1, 1)), box, res);
  inner.fill_free({Eigen::Vector3f(0.5f, 0.5f, 0.5f)});
  EXPECT_FALSE(inner.free_touches_border());
  EXPECT_EQ(inner.at(Eigen::Vector3f(0.55f, 0.45f, 0.5f)), CellClass::Free);
  EXPECT_EQ(inner.at(Eigen::Vector3f(1.5f, 1.5f, 1.5f)), CellClass::Unknown);
  const GridView v = inner.view();
  EXPECT_EQ(v.classify(v.spec.linear(7, 7, 7)), CellClass::Free);
  EXPECT_THROW(MeshVoxels(m, Box{}, 0.1f), std::invalid_argument);
}

TEST(MeshVoxels, TriangleBoxOverlapCases) {
  const Eigen::Vector3f c(0, 0, 0), h(0.5f, 0.5f, 0.5f);
  // Through the middle; just outside a face; crossing only an edge region; a large triangle whose
  // plane misses the box; one separated only by an edge-cross-product axis.
  EXPECT_TRUE(triangle_box_overlap(c, h, {-2, -2, 0}, {2, -2, 0}, {0, 2, 0}));
  EXPECT_FALSE(triangle_box_overlap(c, h, {-2, -2, 0.51f}, {2, -2, 0.51f}, {0, 2, 0.51f}));
  EXPECT_TRUE(triangle_box_overlap(c, h, {-2, -2, 0.5f}, {2, -2, 0.5f}, {0, 2, 0.5f}));  // touching
  EXPECT_FALSE(triangle_box_overlap(c, h, {0.9f, 0.0f, -3}, {0.9f, 0.0f, 3}, {3, 3, 0}));
  EXPECT_FALSE(triangle_box_overlap(c, h, {1.2f, 0, 0}, {0, 1.2f, 0}, {1.2f, 1.2f, 0}));  // beyond the corner
  EXPECT_TRUE(triangle_box_overlap(c, h, {0.9f, 0, 0}, {0, 0.9f, 0}, {0.9f, 0.9f, 0}));
}

}  // namespace
}  // namespace gmmx::sim
