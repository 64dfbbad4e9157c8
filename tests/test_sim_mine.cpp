// The procedural mine: the cell-union mesher against brute force (closed, consistently oriented,
// vertex-manifold, the right volume and area), and the mine itself: deterministic per seed, closed,
// 1 km x 1 km, two levels joined by ramps that are open in the mesh (walked with rays and flood
// filled), tunnel widths and heights measured with rays within 3-6 m and 4-5 m, junctions and dead
// ends that the mesh shows as such, start poses with clearance that a LiDAR scan sees enclosed,
// and loading through load_world("mine").
#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "pipeline/sim/ground_truth.h"
#include "pipeline/sim/lidar.h"
#include "pipeline/sim/procedural_mine.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/world.h"

namespace gmmx::sim {
namespace {

const ProceduralMine& mine(std::uint64_t seed) {
  static std::map<std::uint64_t, ProceduralMine> cache;
  auto it = cache.find(seed);
  if (it == cache.end()) {
    MineConfig c;
    c.seed = seed;
    it = cache.emplace(seed, generate_mine(c)).first;
  }
  return it->second;
}

/// Every directed edge used exactly once and its reverse exactly once: each edge is shared by two
/// triangles of opposite orientation. Returns the number of edges that break this.
std::size_t badly_shared_edges(const TriangleMesh& m) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> directed;
  for (Eigen::Index t = 0; t < m.triangles.cols(); ++t)
    for (int k = 0; k < 3; ++k) ++directed[{m.triangles(k, t), m.triangles((k + 1) % 3, t)}];
  std::size_t bad = 0;
  for (const auto& [e, n] : directed) {
    const auto rev = directed.find({e.second, e.first});
    if (n != 1 || rev == directed.end() || rev->second != 1) ++bad;
  }
  return bad;
}

/// Vertices whose incident triangles do not form one fan around them (the surface touches itself
/// there), or that no triangle uses.
std::size_t non_manifold_vertices(const TriangleMesh& m) {
  std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> link(m.num_vertices());
  for (Eigen::Index t = 0; t < m.triangles.cols(); ++t)
    for (int k = 0; k < 3; ++k)
      link[m.triangles(k, t)].emplace_back(m.triangles((k + 1) % 3, t), m.triangles((k + 2) % 3, t));
  std::size_t bad = 0;
  for (auto& l : link) {
    if (l.empty()) {
      ++bad;
      continue;
    }
    std::map<std::uint32_t, std::uint32_t> next;
    bool ok = true;
    for (const auto& [a, b] : l) ok = ok && next.emplace(a, b).second;
    // One cycle through all link vertices.
    std::size_t steps = 0;
    std::uint32_t v = l[0].first;
    do {
      const auto it = next.find(v);
      if (it == next.end()) {
        ok = false;
        break;
      }
      v = it->second;
      ++steps;
    } while (v != l[0].first && steps <= l.size());
    ok = ok && steps == l.size();
    bad += !ok;
  }
  return bad;
}

/// Signed volume by the divergence theorem: negative when the normals face the inside (as ours do).
double signed_volume(const TriangleMesh& m) {
  double v = 0;
  for (Eigen::Index t = 0; t < m.triangles.cols(); ++t) {
    const Eigen::Vector3d a = m.vertices.col(m.triangles(0, t)).cast<double>();
    const Eigen::Vector3d b = m.vertices.col(m.triangles(1, t)).cast<double>();
    const Eigen::Vector3d c = m.vertices.col(m.triangles(2, t)).cast<double>();
    v += a.dot(b.cross(c)) / 6.0;
  }
  return v;
}

/// Brute-force union of boxes on a dense lattice, and the number of cell faces between a member
/// and a non-member (outside the lattice counts as non-member).
struct DenseUnion {
  Eigen::Vector3i dims;
  std::vector<char> in;
  DenseUnion(const std::vector<CellBox>& boxes, const Eigen::Vector3i& d) : dims(d), in(std::size_t(d.prod()), 0) {
    for (const auto& b : boxes)
      for (int z = b.min.z(); z < b.max.z(); ++z)
        for (int y = b.min.y(); y < b.max.y(); ++y)
          for (int x = b.min.x(); x < b.max.x(); ++x) in[index(x, y, z)] = 1;
  }
  std::size_t index(int x, int y, int z) const { return (std::size_t(z) * std::size_t(dims.y()) + std::size_t(y)) * std::size_t(dims.x()) + std::size_t(x); }
  bool at(int x, int y, int z) const {
    return x >= 0 && y >= 0 && z >= 0 && x < dims.x() && y < dims.y() && z < dims.z() && in[index(x, y, z)];
  }
  std::size_t count() const { return std::size_t(std::count(in.begin(), in.end(), 1)); }
  std::size_t boundary_faces() const {
    std::size_t f = 0;
    for (int z = 0; z < dims.z(); ++z)
      for (int y = 0; y < dims.y(); ++y)
        for (int x = 0; x < dims.x(); ++x)
          if (at(x, y, z))
            f += !at(x - 1, y, z) + !at(x + 1, y, z) + !at(x, y - 1, z) + !at(x, y + 1, z) + !at(x, y, z - 1) + !at(x, y, z + 1);
    return f;
  }
};

CellBox box(int x0, int y0, int z0, int x1, int y1, int z1) { return {Eigen::Vector3i(x0, y0, z0), Eigen::Vector3i(x1, y1, z1)}; }

void expect_closed_manifold(const TriangleMesh& m, const std::string& what) {
  EXPECT_GT(m.num_triangles(), 0u) << what;
  EXPECT_EQ(badly_shared_edges(m), 0u) << what;
  EXPECT_EQ(m.non_manifold_edges(), 0u) << what;
  EXPECT_EQ(non_manifold_vertices(m), 0u) << what;
  for (Eigen::Index t = 0; t < m.triangles.cols(); ++t) {  // no degenerate triangles
    const Eigen::Vector3f a = m.vertices.col(m.triangles(0, t)), b = m.vertices.col(m.triangles(1, t)),
                          c = m.vertices.col(m.triangles(2, t));
    ASSERT_GT((b - a).cross(c - a).norm(), 1e-6f) << what << " triangle " << t;
  }
}

TEST(CellUnionMesh, RandomUnionsAreClosedWithTheBruteForceVolumeAndArea) {
  const Eigen::Vector3i dims(70, 24, 20);  // wider than one 64-bit word in x
  const float cell = 0.5f;
  int with_joins = 0, without = 0;
  for (unsigned seed = 1; seed <= 60; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> px(0, dims.x() - 1), py(0, dims.y() - 1), pz(0, dims.z() - 1), len(1, 9);
    std::vector<CellBox> boxes;
    for (int i = 0; i < 40; ++i) {
      const Eigen::Vector3i lo(px(rng), py(rng), pz(rng));
      const Eigen::Vector3i hi = (lo + Eigen::Vector3i(len(rng), len(rng), len(rng))).cwiseMin(dims);
      boxes.push_back({lo, hi});
    }
    const CellUnionMesh u = mesh_cell_union(boxes, dims, cell, Eigen::Vector3f(1.0f, -2.0f, 3.0f));
    expect_closed_manifold(u.mesh, "seed " + std::to_string(seed));
    const DenseUnion ref(boxes, dims);
    EXPECT_EQ(u.free_cells, ref.count() + u.joined_cells) << seed;
    // The enclosed volume is the free cells', and the normals face them (negative signed volume).
    EXPECT_NEAR(signed_volume(u.mesh), -double(u.free_cells) * 0.125, 1e-3 * double(u.free_cells)) << seed;
    const Box b = u.mesh.bounds();
    EXPECT_GE(b.min.x(), 1.0f - 1e-6f);
    EXPECT_LE(b.max.z(), 3.0f + 10.0f + 1e-5f);
    if (u.joined_cells == 0) {  // then the surface is exactly the brute-force boundary faces
      EXPECT_NEAR(u.mesh.area(), double(ref.boundary_faces()) * 0.25, 1e-3) << seed;
    }
    ++(u.joined_cells > 0 ? with_joins : without);
  }
  EXPECT_GT(with_joins, 5);  // both kinds of union occur
  EXPECT_GT(without, 5);
}

TEST(CellUnionMesh, EdgeAndCornerContactsAreJoined) {
  const Eigen::Vector3i dims(8, 8, 8);
  struct Case {
    const char* what;
    std::vector<CellBox> boxes;
  };
  const std::vector<Case> cases = {
      {"two cubes sharing an edge along z", {box(1, 1, 1, 3, 3, 3), box(3, 3, 1, 5, 5, 3)}},
      {"two cubes sharing an edge along x", {box(1, 1, 1, 3, 3, 3), box(1, 3, 3, 3, 5, 5)}},
      {"two cubes sharing an edge along y", {box(1, 1, 1, 3, 3, 3), box(3, 1, 3, 5, 3, 5)}},
      {"two cubes sharing a corner", {box(1, 1, 1, 3, 3, 3), box(3, 3, 3, 5, 5, 5)}},
      {"the other corner diagonal", {box(3, 1, 1, 5, 3, 3), box(1, 3, 3, 3, 5, 5)}},
      // A 2 x 2 x 2 block less two opposite cells: rock touching rock at a corner.
      {"rock corner contact", {box(3, 2, 2, 4, 3, 3), box(3, 3, 2, 4, 4, 3), box(2, 2, 3, 3, 4, 4), box(2, 3, 2, 3, 4, 3),
                               box(3, 2, 3, 4, 3, 4)}},
  };
  for (const auto& c : cases) {
    const CellUnionMesh u = mesh_cell_union(c.boxes, dims, 1.0f, Eigen::Vector3f::Zero());
    EXPECT_GT(u.joined_cells, 0u) << c.what;
    expect_closed_manifold(u.mesh, c.what);
    EXPECT_NEAR(signed_volume(u.mesh), -double(u.free_cells), 1e-4) << c.what;
    EXPECT_EQ(u.free_cells, DenseUnion(c.boxes, dims).count() + u.joined_cells) << c.what;
  }
  // Faces meeting at T-junctions: a slab with a smaller box on top and one at its side.
  const std::vector<CellBox> t = {box(1, 1, 1, 7, 7, 3), box(2, 3, 3, 4, 5, 6), box(7, 2, 1, 8, 3, 2)};
  const CellUnionMesh u = mesh_cell_union(t, Eigen::Vector3i(8, 8, 7), 1.0f, Eigen::Vector3f::Zero());
  EXPECT_EQ(u.joined_cells, 0u);
  expect_closed_manifold(u.mesh, "T-junctions");
  EXPECT_NEAR(u.mesh.area(), double(DenseUnion(t, Eigen::Vector3i(8, 8, 7)).boundary_faces()), 1e-4);
}

TEST(CellUnionMesh, RejectsBadInput) {
  const Eigen::Vector3i dims(4, 4, 4);
  EXPECT_THROW(mesh_cell_union({box(0, 0, 0, 5, 1, 1)}, dims, 1.0f, Eigen::Vector3f::Zero()), std::invalid_argument);
  EXPECT_THROW(mesh_cell_union({box(-1, 0, 0, 1, 1, 1)}, dims, 1.0f, Eigen::Vector3f::Zero()), std::invalid_argument);
  EXPECT_THROW(mesh_cell_union({box(1, 1, 1, 1, 2, 2)}, dims, 1.0f, Eigen::Vector3f::Zero()), std::invalid_argument);
  EXPECT_THROW(mesh_cell_union({}, dims, 0.0f, Eigen::Vector3f::Zero()), std::invalid_argument);
  EXPECT_THROW(mesh_cell_union({}, Eigen::Vector3i(0, 4, 4), 1.0f, Eigen::Vector3f::Zero()), std::invalid_argument);
}

TEST(ProceduralMine, SameSeedSameMeshOtherSeedOther) {
  MineConfig c;
  c.seed = 1;
  const ProceduralMine again = generate_mine(c);
  EXPECT_EQ(again.mesh.hash(), mine(1).mesh.hash());
  EXPECT_EQ(again.layout.start_positions, mine(1).layout.start_positions);
  EXPECT_NE(mine(2).mesh.hash(), mine(1).mesh.hash());
}

TEST(ProceduralMine, ClosedOneKilometreSquareAndInsideItsBox) {
  for (std::uint64_t seed : {1, 2}) {
    const ProceduralMine& m = mine(seed);
    expect_closed_manifold(m.mesh, "mine seed " + std::to_string(seed));
    // Few enough triangles for Embree and the LiDAR (a few 100k).
    EXPECT_LT(m.mesh.num_triangles(), 500000u);
    const Box b = m.mesh.bounds();
    EXPECT_TRUE(m.bounds.contains(b.min) && m.bounds.contains(b.max));
    EXPECT_GE(b.size().x(), 1000.0f);
    EXPECT_GE(b.size().y(), 1000.0f);
    EXPECT_NEAR(signed_volume(m.mesh), -double(m.free_cells) * 0.125, 1e-5 * double(m.free_cells));
  }
}

/// Points every ~1 m along a tunnel's floor centreline, `above` metres over the floor.
std::vector<Eigen::Vector3f> along(const MineLayout::Tunnel& t, float above, float step = 1.0f) {
  std::vector<Eigen::Vector3f> pts;
  for (std::size_t i = 1; i < t.path.size(); ++i) {
    const Eigen::Vector3f a = t.path[i - 1], b = t.path[i];
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step)));
    for (int k = 0; k < n; ++k) pts.push_back(a + (b - a) * (float(k) / float(n)) + Eigen::Vector3f(0, 0, above));
  }
  pts.push_back(t.path.back() + Eigen::Vector3f(0, 0, above));
  return pts;
}

TEST(ProceduralMine, LevelsAreJoinedByRampsOpenInTheMesh) {
  const ProceduralMine& m = mine(1);
  const MineLayout& L = m.layout;
  // The graph: one component containing both levels, joined only through ramps.
  std::vector<std::vector<int>> adj(L.nodes.size());
  int ramps = 0;
  for (const auto& t : L.tunnels) {
    adj[std::size_t(t.a)].push_back(t.b);
    adj[std::size_t(t.b)].push_back(t.a);
    const int la = L.node_level[std::size_t(t.a)], lb = L.node_level[std::size_t(t.b)];
    if (t.kind == MineLayout::Kind::Ramp) {
      ++ramps;
      EXPECT_EQ(lb, la + 1);
      // Grade: rise over the run of the path at most 0.2 anywhere.
      for (std::size_t i = 1; i < t.path.size(); ++i) {
        const Eigen::Vector3f d = t.path[i] - t.path[i - 1];
        EXPECT_LE(std::abs(d.z()), 0.2f * d.head<2>().norm() + 1e-3f);
      }
    } else {
      EXPECT_EQ(la, lb);
    }
  }
  EXPECT_EQ(ramps, 2);
  std::vector<char> seen(L.nodes.size(), 0);
  std::vector<int> stack{0};
  seen[0] = 1;
  while (!stack.empty()) {
    const int v = stack.back();
    stack.pop_back();
    for (int w : adj[std::size_t(v)])
      if (!seen[std::size_t(w)]) seen[std::size_t(w)] = 1, stack.push_back(w);
  }
  EXPECT_EQ(std::count(seen.begin(), seen.end(), 1), static_cast<long>(L.nodes.size()));
  std::set<int> levels(L.node_level.begin(), L.node_level.end());
  EXPECT_EQ(levels, (std::set<int>{0, 1}));

  // The mesh: every tunnel can be flown along its centreline 2 m above the floor with >= 1 m
  // clearance, each step visible from the last (no wall in between).
  const RayCaster rc(m.mesh);
  for (const auto& t : L.tunnels) {
    const auto pts = along(t, 2.0f);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      ASSERT_GE(rc.closest_distance(pts[i], 2.0f), 0.99f) << "tunnel " << t.a << "-" << t.b << " at " << pts[i].transpose();
      if (i == 0) continue;
      const Eigen::Vector3f d = pts[i] - pts[i - 1];
      ASSERT_EQ(rc.intersect(pts[i - 1], d.normalized(), 0.0f, d.norm()), RayCaster::kNoHit) << pts[i].transpose();
    }
  }

  // And a flood fill of a voxelisation of the mesh around the first ramp reaches its top from its
  // bottom (the mesh's free space is connected through it).
  const MineLayout::Tunnel* ramp = nullptr;
  for (const auto& t : L.tunnels)
    if (t.kind == MineLayout::Kind::Ramp) ramp = &t;
  ASSERT_NE(ramp, nullptr);
  Box around;
  around.min = around.max = ramp->path.front();
  for (const auto& p : ramp->path) around.min = around.min.cwiseMin(p), around.max = around.max.cwiseMax(p);
  around.min -= Eigen::Vector3f(8, 8, 1);
  around.max += Eigen::Vector3f(8, 8, 7);
  MeshVoxels vox(m.mesh, around, 0.25f);
  const Eigen::Vector3f bottom = ramp->path.front() + Eigen::Vector3f(0, 0, 2), top = ramp->path.back() + Eigen::Vector3f(0, 0, 2);
  vox.fill_free({bottom});
  EXPECT_EQ(vox.at(bottom), CellClass::Free);
  EXPECT_EQ(vox.at(top), CellClass::Free);
}

TEST(ProceduralMine, TunnelWidthsAndHeightsMeasuredOnTheMesh) {
  const MineConfig cfg;
  for (std::uint64_t seed : {1, 2}) {
    const ProceduralMine& m = mine(seed);
    const MineLayout& L = m.layout;
    const RayCaster rc(m.mesh);
    // Corners of every path and every node: measurements keep 9 m away from them (junction rooms,
    // leg ends past corners).
    std::vector<Eigen::Vector3f> keep_off;
    for (const auto& t : L.tunnels)
      for (std::size_t i = 0; i < t.path.size(); ++i)
        if (i == 0 || i + 1 == t.path.size() || (t.path[i + 1] - t.path[i]).head<2>().normalized().dot(
                                                     (t.path[i] - t.path[i - 1]).head<2>().normalized()) < 0.99f)
          keep_off.push_back(t.path[i]);
    std::size_t measured = 0;
    float w_min = 1e9f, w_max = 0, h_min = 1e9f, h_max = 0;
    for (const auto& t : L.tunnels) {
      for (std::size_t i = 1; i < t.path.size(); ++i) {
        const Eigen::Vector3f a = t.path[i - 1], b = t.path[i];
        const Eigen::Vector3f dir = Eigen::Vector3f(b.x() - a.x(), b.y() - a.y(), 0).normalized();
        const Eigen::Vector3f side(-dir.y(), dir.x(), 0);
        const float len = (b - a).head<2>().norm();
        // Off the lattice planes (multiples of 0.5 m) so no ray runs along a face.
        for (float s = 0.25f; s < len; s += 7.0f) {
          Eigen::Vector3f p = a + (b - a) * (s / len) + Eigen::Vector3f(0, 0, 2.1f);  // off the planes too
          bool near = false;
          for (const auto& q : keep_off) near = near || (q - p).head<2>().norm() < 9.0f;
          if (near) continue;
          const float w = rc.intersect(p, side) + rc.intersect(p, -side);
          const float h = rc.intersect(p, Eigen::Vector3f::UnitZ()) + rc.intersect(p, -Eigen::Vector3f::UnitZ());
          w_min = std::min(w_min, w), w_max = std::max(w_max, w);
          h_min = std::min(h_min, h), h_max = std::max(h_max, h);
          ++measured;
        }
      }
    }
    EXPECT_GT(measured, 1000u);
    EXPECT_GE(w_min, cfg.min_width_m - 1e-3f) << seed;
    EXPECT_LE(w_max, cfg.max_width_m + 1e-3f) << seed;
    EXPECT_GE(h_min, cfg.min_height_m - 1e-3f) << seed;
    EXPECT_LE(h_max, cfg.max_height_m + 1e-3f) << seed;
    // Both ends of the width range occur (the roughness and the nominal widths span it).
    EXPECT_LT(w_min, cfg.min_width_m + 0.6f);
    EXPECT_GT(w_max, cfg.max_width_m - 0.6f);
  }
}

const std::array<Eigen::Vector3f, 4> kAxes = {Eigen::Vector3f(1, 0, 0), Eigen::Vector3f(-1, 0, 0),
                                              Eigen::Vector3f(0, 1, 0), Eigen::Vector3f(0, -1, 0)};

TEST(ProceduralMine, JunctionsAndDeadEndsAreWhatTheMeshShows) {
  const ProceduralMine& m = mine(1);
  const MineLayout& L = m.layout;
  const RayCaster rc(m.mesh);
  ASSERT_GE(L.junctions.size(), 20u);
  ASSERT_GE(L.dead_ends.size(), 20u);
  for (int n : L.junctions) EXPECT_GE(L.degree(n), 3);
  for (int n : L.dead_ends) EXPECT_EQ(L.degree(n), 1);
  // A junction: from the room's centre 2 m above the floor, at least 3 of the 4 axis directions are
  // open for more than 15 m (the tunnels leave along lattice axes).
  for (int n : L.junctions) {
    const Eigen::Vector3f p = L.nodes[std::size_t(n)] + Eigen::Vector3f(0.25f, 0.25f, 2.1f);
    int open = 0;
    for (const Eigen::Vector3f& d : kAxes)
      open += rc.intersect(p, d) > 15.0f;
    EXPECT_GE(open, 3) << "junction " << n << " at " << p.transpose();
  }
  // A dead end: the tunnel stops within 5 m beyond its tip, and only one axis direction is open.
  for (int n : L.dead_ends) {
    const Eigen::Vector3f p = L.nodes[std::size_t(n)] + Eigen::Vector3f(0.25f, 0.25f, 2.1f);
    int open = 0;
    for (const Eigen::Vector3f& d : kAxes) {
      const float r = rc.intersect(p, d);
      open += r > 15.0f;
      EXPECT_LT(r, 2000.0f);
    }
    EXPECT_EQ(open, 1) << "dead end " << n << " at " << p.transpose();
  }
}

TEST(ProceduralMine, StartPosesHaveClearanceAndSeeWalls) {
  for (std::uint64_t seed : {1, 2}) {
    const ProceduralMine& m = mine(seed);
    const MineLayout& L = m.layout;
    const RayCaster rc(m.mesh);
    ASSERT_EQ(L.start_positions.size(), 3u);
    std::set<int> levels;
    std::set<std::string> names(L.start_names.begin(), L.start_names.end());
    EXPECT_EQ(names.size(), 3u);
    const Lidar lidar;
    for (std::size_t i = 0; i < L.start_positions.size(); ++i) {
      const Eigen::Vector3f p = L.start_positions[i];
      EXPECT_GE(rc.closest_distance(p), 1.5f) << L.start_names[i];
      EXPECT_FLOAT_EQ(rc.closest_distance(p, 10.0f), L.start_clearance_m[i]);
      for (int n = 0; n < static_cast<int>(L.nodes.size()); ++n)
        if ((L.nodes[std::size_t(n)] - p).head<2>().norm() < 1.0f && std::abs(L.nodes[std::size_t(n)].z() - p.z()) < 4.0f)
          levels.insert(L.node_level[std::size_t(n)]);
      // Enclosed: rays in 2000 random directions all hit the mesh.
      std::mt19937 rng(static_cast<unsigned>(seed * 10 + i));
      std::normal_distribution<float> g;
      Eigen::Matrix3Xf d(3, 2000);
      for (int k = 0; k < 2000; ++k) d.col(k) = Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
      std::vector<float> out(2000);
      rc.intersect(p, d, 0.0f, RayCaster::kNoHit, out.data(), nullptr);
      EXPECT_EQ(std::count(out.begin(), out.end(), RayCaster::kNoHit), 0) << L.start_names[i];
      // A LiDAR scan from the start: the walls are within a few metres, most beams return.
      Pose T = Pose::Identity();
      T.translation() = p.cast<double>();
      T.linear() = Eigen::AngleAxisd(L.start_yaw_rad[i], Eigen::Vector3d::UnitZ()).toRotationMatrix();
      const Frame f = lidar.scan(rc, T, 0.0, 0);
      ASSERT_GT(f.points.cols(), lidar.config().rays() / 2) << L.start_names[i];
      const float nearest = f.points.colwise().norm().minCoeff();
      EXPECT_LT(nearest, 6.0f) << L.start_names[i];  // a junction room is at most 8 m across
      EXPECT_GT(nearest, 1.0f) << L.start_names[i];
    }
    EXPECT_EQ(levels, (std::set<int>{0, 1})) << "starts on both levels, seed " << seed;
  }
}

TEST(ProceduralMine, OtherSeedsGenerate) {
  for (std::uint64_t seed = 3; seed <= 8; ++seed) {
    MineConfig c;
    c.seed = seed;
    const ProceduralMine m = generate_mine(c);
    EXPECT_EQ(m.layout.start_positions.size(), 3u) << seed;
    EXPECT_EQ(m.mesh.non_manifold_edges(), 0u) << seed;
  }
}

TEST(ProceduralMine, RejectsBadConfig) {
  auto bad = [](auto change) {
    MineConfig c;
    change(c);
    EXPECT_THROW(generate_mine(c), std::invalid_argument);
  };
  bad([](MineConfig& c) { c.levels = 0; });
  bad([](MineConfig& c) { c.cell_m = 0.0f; });
  bad([](MineConfig& c) { c.min_width_m = 7.0f; });
  bad([](MineConfig& c) { c.extent_m.x() = 50.0f; });
  bad([](MineConfig& c) { c.extent_m.y() = std::nanf(""); });
  bad([](MineConfig& c) { c.level_spacing_m = 5.0f; });
  bad([](MineConfig& c) { c.node_jitter = 0.3f; });
  bad([](MineConfig& c) { c.max_ramp_grade = 0.0f; });
  bad([](MineConfig& c) { c.max_stub_m = 100.0f; });
  bad([](MineConfig& c) { c.num_starts = 0; });
  // A grade no lattice edge can reach is a clear runtime error.
  MineConfig steep;
  steep.max_ramp_grade = 0.05f;
  EXPECT_THROW(generate_mine(steep), std::runtime_error);
}

TEST(ProceduralMine, LoadsAsTheMineWorld) {
  const World w = load_world("mine", 2);
  EXPECT_EQ(w.name, "mine");
  EXPECT_EQ(w.mesh.hash(), mine(2).mesh.hash());
  EXPECT_EQ(w.bounds.min, mine(2).bounds.min);
  EXPECT_EQ(w.bounds.max, mine(2).bounds.max);
  ASSERT_EQ(w.starts.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(w.starts[i].name, mine(2).layout.start_names[i]);
    EXPECT_EQ(w.starts[i].position_m, mine(2).layout.start_positions[i].cast<double>());
    EXPECT_TRUE(w.bounds.contains(w.starts[i].position_m.cast<float>()));
  }
  bool listed = false;
  for (const auto& info : builtin_worlds()) listed = listed || (info.name == "mine" && info.available);
  EXPECT_TRUE(listed);
}

}  // namespace
}  // namespace gmmx::sim
