// The Embree ray caster against analytic scenes (a box room, a sphere, a plane) and against the
// brute-force double-precision reference (tests/reference/ray_mesh.h) on small meshes; packets,
// single rays and thread counts agree; closest-point queries against the exhaustive reference.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "pipeline/sim/ray_caster.h"
#include "reference/ray_mesh.h"
#include "support/test_meshes.h"

namespace gmmx::sim {
namespace {

// Embree intersects in float32: hit distances of rays up to ~20 m agree with exact geometry to a
// few ulps of the range (~2e-6 m); 1e-4 m leaves margin for Embree's robust-mode epsilon.
constexpr double kRangeTol = 1e-4;

Eigen::Matrix3Xf random_dirs(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  Eigen::Matrix3Xf d(3, n);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3f v(g(rng), g(rng), g(rng));
    d.col(i) = v.normalized();
  }
  return d;
}

/// A UV sphere: `rings` latitude bands, `segments` longitudes; closed.
TriangleMesh uv_sphere(const Eigen::Vector3f& c, float r, int rings, int segments) {
  TriangleMesh m;
  std::vector<Eigen::Vector3f> v;
  v.push_back(c + Eigen::Vector3f(0, 0, r));
  for (int i = 1; i < rings; ++i)
    for (int j = 0; j < segments; ++j) {
      const double th = M_PI * i / rings, ph = 2 * M_PI * j / segments;
      v.push_back(c + r * Eigen::Vector3d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)).cast<float>());
    }
  v.push_back(c - Eigen::Vector3f(0, 0, r));
  std::vector<Eigen::Vector3i> t;
  auto id = [segments](int i, int j) { return 1 + (i - 1) * segments + (j % segments); };
  for (int j = 0; j < segments; ++j) t.emplace_back(0, id(1, j), id(1, j + 1));
  for (int i = 1; i + 1 < rings; ++i)
    for (int j = 0; j < segments; ++j) {
      t.emplace_back(id(i, j), id(i + 1, j), id(i + 1, j + 1));
      t.emplace_back(id(i, j), id(i + 1, j + 1), id(i, j + 1));
    }
  const int south = static_cast<int>(v.size()) - 1;
  for (int j = 0; j < segments; ++j) t.emplace_back(south, id(rings - 1, j + 1), id(rings - 1, j));
  m.vertices.resize(3, static_cast<Eigen::Index>(v.size()));
  for (std::size_t i = 0; i < v.size(); ++i) m.vertices.col(static_cast<Eigen::Index>(i)) = v[i];
  m.triangles.resize(3, static_cast<Eigen::Index>(t.size()));
  for (std::size_t i = 0; i < t.size(); ++i) m.triangles.col(static_cast<Eigen::Index>(i)) = t[i].cast<std::uint32_t>();
  return m;
}

TEST(RayCaster, BoxRoomMatchesAnalyticDistances) {
  const Eigen::Vector3f lo(0, 0, 0), hi(12, 8, 3);
  const RayCaster rc(box_mesh(lo, hi));
  const Eigen::Vector3f o(2.0f, 3.0f, 1.5f);
  const Eigen::Matrix3Xf d = random_dirs(5000, 1);
  std::vector<float> out(5000);
  rc.intersect(o, d, 0.0f, 100.0f, out.data(), nullptr);
  for (int i = 0; i < d.cols(); ++i) {
    // Inside an axis-aligned box: the nearest exit over the three axes.
    double t = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k) {
      const double dk = double(d(k, i));
      if (dk > 0) t = std::min(t, (double(hi[k]) - double(o[k])) / dk);
      if (dk < 0) t = std::min(t, (double(lo[k]) - double(o[k])) / dk);
    }
    ASSERT_NEAR(out[static_cast<std::size_t>(i)], t, kRangeTol) << i;
  }
  // The single-ray path and t_far: a ray along +x hits x = 12 at 10 m; with t_far 9 m nothing.
  EXPECT_NEAR(rc.intersect(o, Eigen::Vector3f::UnitX()), 10.0, kRangeTol);
  EXPECT_EQ(rc.intersect(o, Eigen::Vector3f::UnitX(), 0.0f, 9.0f), RayCaster::kNoHit);
  // t_near skips nothing here (the walls are beyond it) but excludes hits before it.
  EXPECT_EQ(rc.intersect(o, Eigen::Vector3f::UnitX(), 10.5f, 100.0f), RayCaster::kNoHit);
}

TEST(RayCaster, PlaneMatchesAnalyticDistancesAndMisses) {
  const RayCaster rc(test::ground_plane());
  const Eigen::Vector3f o(3.0f, -2.0f, 1.7f);
  const Eigen::Matrix3Xf d = random_dirs(4000, 2);
  std::vector<float> out(4000);
  rc.intersect(o, d, 0.0f, 500.0f, out.data(), nullptr);
  int hits = 0;
  for (int i = 0; i < d.cols(); ++i) {
    const double t = d(2, i) < 0 ? -1.7 / double(d(2, i)) : std::numeric_limits<double>::infinity();
    if (t <= 500.0) {
      ++hits;
      // Relative: grazing rays travel far.
      ASSERT_NEAR(out[static_cast<std::size_t>(i)], t, kRangeTol * std::max(1.0, t / 10.0)) << i;
    } else {
      ASSERT_EQ(out[static_cast<std::size_t>(i)], RayCaster::kNoHit) << i << " t=" << t;
    }
  }
  EXPECT_GT(hits, 1800);
}

TEST(RayCaster, SphereFromInsideWithinTessellationError) {
  const Eigen::Vector3f c(1.0f, 2.0f, 3.0f);
  const float r = 5.0f;
  const int rings = 90, segments = 180;  // 2 deg facets
  const RayCaster rc(uv_sphere(c, r, rings, segments));
  // From the centre every hit lies between the facet planes' distance and r: the largest gap is a
  // quad facet's half-diagonal angle, under 2 deg: r (1 - cos(1.5 deg)) = 1.7 mm < 2 mm.
  const double sagitta = double(r) * (1.0 - std::cos(1.5 * M_PI / 180.0)) + kRangeTol;
  const Eigen::Matrix3Xf d = random_dirs(5000, 3);
  std::vector<float> out(5000);
  rc.intersect(c, d, 0.0f, 100.0f, out.data(), nullptr);
  for (float t : out) {
    ASSERT_LE(double(t), double(r) + kRangeTol);
    ASSERT_GE(double(t), double(r) - sagitta);
  }
  // From off-centre the analytic ray-sphere distance, within the tessellation error over cos of
  // the incidence angle (bounded: the origin is 2 m from the centre of a 5 m sphere).
  const Eigen::Vector3f o = c + Eigen::Vector3f(1.2f, -1.0f, 1.2f);
  rc.intersect(o, d, 0.0f, 100.0f, out.data(), nullptr);
  for (int i = 0; i < d.cols(); ++i) {
    const Eigen::Vector3d oc = (o - c).cast<double>(), dd = d.col(i).cast<double>();
    const double b = oc.dot(dd), cc = oc.squaredNorm() - double(r) * double(r);
    const double t = -b + std::sqrt(b * b - cc);
    ASSERT_NEAR(out[static_cast<std::size_t>(i)], t, 2.0 * sagitta) << i;
  }
}

TEST(RayCaster, EmbreeMatchesBruteForceReference) {
  // A random triangle soup plus the sphere: hit or miss and distance from the reference
  // (Moller-Trumbore in double) for rays from several origins.
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-4.0f, 4.0f);
  TriangleMesh soup = uv_sphere(Eigen::Vector3f::Zero(), 6.0f, 12, 24);
  TriangleMesh tris;
  tris.vertices.resize(3, 300);
  tris.triangles.resize(3, 100);
  for (int i = 0; i < 300; ++i) tris.vertices.col(i) << u(rng), u(rng), u(rng);
  for (int t = 0; t < 100; ++t) tris.triangles.col(t) << 3 * t, 3 * t + 1, 3 * t + 2;
  soup.append(tris);
  const RayCaster rc(soup);
  int mismatched = 0, compared = 0;
  for (const Eigen::Vector3f& o : {Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1.5f, -2.0f, 0.5f), Eigen::Vector3f(-3, 1, 2)}) {
    const Eigen::Matrix3Xf d = random_dirs(3000, 6);
    std::vector<float> out(3000);
    rc.intersect(o, d, 0.0f, 100.0f, out.data(), nullptr, TraceMode::Packet16);
    for (int i = 0; i < d.cols(); ++i) {
      const double ref = reference::ray_mesh(soup, o.cast<double>(), d.col(i).cast<double>());
      ++compared;
      if (std::isinf(ref) != (out[static_cast<std::size_t>(i)] == RayCaster::kNoHit) ||
          (!std::isinf(ref) && std::abs(double(out[static_cast<std::size_t>(i)]) - ref) > kRangeTol))
        ++mismatched;
    }
  }
  // Rays through a shared edge of two random triangles are measure-zero events: none expected.
  EXPECT_EQ(mismatched, 0) << "of " << compared;
}

TEST(RayCaster, PacketsSingleRaysAndThreadsAgree) {
  const TriangleMesh m = uv_sphere(Eigen::Vector3f(0.3f, 0.1f, 0.0f), 7.0f, 40, 80);
  const RayCaster rc(m);
  const Eigen::Matrix3Xf d = random_dirs(10007, 8);  // not a multiple of 16 or of the block size
  std::vector<std::uint32_t> order(10007);
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<std::uint32_t>((i * 7919) % order.size());
  std::vector<float> a(10007), b(10007), c(10007), e(10007);
  const rt::ThreadBudget two(2);
  rc.intersect(Eigen::Vector3f::Zero(), d, 0.0f, 100.0f, a.data(), nullptr, TraceMode::Single);
  rc.intersect(Eigen::Vector3f::Zero(), d, 0.0f, 100.0f, b.data(), nullptr, TraceMode::Packet16);
  rc.intersect(Eigen::Vector3f::Zero(), d, 0.0f, 100.0f, c.data(), &two, TraceMode::Packet16);
  rc.intersect(Eigen::Vector3f::Zero(), d, 0.0f, 100.0f, e.data(), &two, TraceMode::Packet16, order.data());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_NEAR(a[i], b[i], 1e-5f) << i;  // packet and single kernels may round differently
    ASSERT_EQ(b[i], c[i]) << i;           // the thread split never changes a ray's result
    ASSERT_EQ(b[i], e[i]) << i;           // nor does the order (packets of the same kernel)
  }
}

TEST(RayCaster, ClosestDistanceMatchesReference) {
  TriangleMesh m = uv_sphere(Eigen::Vector3f::Zero(), 3.0f, 10, 20);
  m.append(box_mesh(Eigen::Vector3f(-8, -8, -8), Eigen::Vector3f(8, 8, 8)));
  const RayCaster rc(m);
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(-7.5f, 7.5f);
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3f p(u(rng), u(rng), u(rng));
    const double ref = reference::point_mesh_distance(m, p.cast<double>());
    ASSERT_NEAR(rc.closest_distance(p), ref, 1e-4) << p.transpose();
    // Within a radius smaller than the distance: none.
    if (ref > 0.1) {
      ASSERT_EQ(rc.closest_distance(p, static_cast<float>(ref) * 0.9f), RayCaster::kNoHit);
    }
  }
  const RayCaster empty{TriangleMesh{}};
  EXPECT_EQ(empty.closest_distance(Eigen::Vector3f::Zero()), RayCaster::kNoHit);
  EXPECT_EQ(empty.intersect(Eigen::Vector3f::Zero(), Eigen::Vector3f::UnitX()), RayCaster::kNoHit);
}

TEST(RayCaster, RejectsInvalidMesh) {
  TriangleMesh m = box_mesh(Eigen::Vector3f::Zero(), Eigen::Vector3f::Ones());
  m.triangles(1, 3) = 99;
  EXPECT_THROW(RayCaster{m}, io::FormatError);
}

}  // namespace
}  // namespace gmmx::sim
