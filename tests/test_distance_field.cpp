// Distance fields (pipeline/planner/distance_field.h): the Felzenszwalb-Huttenlocher EDT against
// brute force and scipy.ndimage.distance_transform_edt, frontiers and their fields against brute force.
#include <cmath>
#include <limits>
#include <cstdio>
#include <fstream>
#include <vector>

#include <gtest/gtest.h>

#include "pipeline/planner/distance_field.h"
#include "reference/planner_reference.h"
#include "support/test_grid.h"
#include "support/philox_words.h"
#include "support/test_support.h"

namespace gmmx::planner {
namespace {

// Squared distances are integers below 2^24, exact in float: the EDT must match exactly.
constexpr double kExact = 0.0;
// Metre fields: sqrt and scaling in float, relative 1e-6.
constexpr double kMetreRelTol = 1e-6;
// Geodesic: Dijkstra in double stored as float vs Bellman-Ford in double.
constexpr double kGeodesicTol = 1e-5;

/// Philox uniform doubles in [0, 1) for a fixed seed.
struct Rng : test::PhiloxWords {
  explicit Rng(unsigned seed) : PhiloxWords(seed, 0xd15u, 1) {}
};

std::vector<std::uint8_t> random_sites(const Eigen::Vector3i& dims, double density, Rng& r) {
  std::vector<std::uint8_t> s(static_cast<std::size_t>(dims.prod()));
  for (auto& v : s) v = r() < density ? 1 : 0;
  return s;
}

TEST(DistanceTransform, MatchesBruteForceOnRandomGrids) {
  Rng r(1);
  const Eigen::Vector3i shapes[] = {{13, 11, 7}, {1, 9, 8}, {17, 1, 5}, {6, 7, 1}, {1, 1, 23}, {20, 16, 12}};
  for (int threads : {1, 2}) {
    const rt::ThreadBudget budget(threads);
    for (const auto& dims : shapes)
      for (double density : {0.0, 0.002, 0.05, 0.4, 1.0}) {
        const auto sites = random_sites(dims, density, r);
        std::vector<float> got(sites.size());
        squared_distance_transform(sites.data(), dims, got.data(), budget);
        const auto ref = reference::squared_distance_brute(sites, dims);
        for (std::size_t i = 0; i < got.size(); ++i) {
          if (std::isinf(ref[i])) {
            ASSERT_TRUE(std::isinf(got[i])) << i;
          } else {
            ASSERT_NEAR(got[i], ref[i], kExact) << "cell " << i << " dims " << dims.transpose() << " density " << density;
          }
        }
      }
  }
}

TEST(DistanceTransform, AnisotropicMatchesBruteForce) {
  // The oblate-vehicle metric dx^2 + dy^2 + (s dz)^2, against a direct minimum over every site.
  Rng r(3);
  const rt::ThreadBudget budget(2);
  for (const float s : {1.0f, 2.0f, 3.5f}) {
    const Eigen::Vector3i dims(9, 8, 7);
    const auto sites = random_sites(dims, 0.03, r);
    std::vector<float> got(sites.size());
    squared_distance_transform(sites.data(), dims, got.data(), budget, s);
    for (int z = 0; z < dims.z(); ++z)
      for (int y = 0; y < dims.y(); ++y)
        for (int x = 0; x < dims.x(); ++x) {
          double best = std::numeric_limits<double>::infinity();
          for (int z2 = 0; z2 < dims.z(); ++z2)
            for (int y2 = 0; y2 < dims.y(); ++y2)
              for (int x2 = 0; x2 < dims.x(); ++x2) {
                if (!sites[static_cast<std::size_t>(x2 + dims.x() * (y2 + dims.y() * z2))]) continue;
                const double dz = static_cast<double>(s) * (z - z2);
                best = std::min(best, double((x - x2) * (x - x2) + (y - y2) * (y - y2)) + dz * dz);
              }
          const float g = got[static_cast<std::size_t>(x + dims.x() * (y + dims.y() * z))];
          if (std::isinf(best))
            ASSERT_TRUE(std::isinf(g));
          else
            ASSERT_NEAR(g, best, 1e-3 * (1.0 + best)) << "s " << s << " cell " << x << "," << y << "," << z;
        }
  }
  std::vector<std::uint8_t> one(8, 1);
  std::vector<float> out(8);
  EXPECT_THROW(squared_distance_transform(one.data(), {2, 2, 2}, out.data(), budget, 0.5f), std::invalid_argument);
}

TEST(DistanceTransform, TruncatedIsExactUpToItsRangeAndABoundBeyond) {
  // Against the full transform (itself equal to brute force above): equal where the distance is
  // within R cells, above R^2 (and a lower bound) where it is not.
  Rng r(4);
  const Eigen::Vector3i shapes[] = {{23, 19, 11}, {1, 9, 8}, {17, 1, 5}, {40, 30, 20}};
  for (int threads : {1, 2}) {
    const rt::ThreadBudget budget(threads);
    for (const auto& dims : shapes)
      for (double density : {0.0, 0.003, 0.05, 1.0})
        for (const float s : {1.0f, 2.0f, 3.5f}) {
          const auto sites = random_sites(dims, density, r);
          std::vector<float> got(sites.size()), full(sites.size());
          squared_distance_transform(sites.data(), dims, full.data(), budget, s);
          for (int R : {0, 1, 3, 6, 50}) {
            truncated_squared_distance_transform(sites.data(), dims, got.data(), budget, s, R);
            const float r2 = static_cast<float>(R) * static_cast<float>(R);
            for (std::size_t i = 0; i < got.size(); ++i) {
              if (full[i] <= r2) {
                ASSERT_EQ(got[i], full[i]) << "cell " << i << " dims " << dims.transpose() << " s " << s << " R " << R;
              } else {
                ASSERT_GT(got[i], r2) << "cell " << i << " R " << R;
                ASSERT_GE(got[i], full[i]) << "cell " << i << " R " << R;
              }
            }
          }
        }
  }
  std::vector<std::uint8_t> one(8, 1);
  std::vector<float> out(8);
  EXPECT_THROW(truncated_squared_distance_transform(one.data(), {2, 2, 2}, out.data(), rt::ThreadBudget(1), 1.0f, -1),
               std::invalid_argument);
}

TEST(DistanceTransform, ObstacleFieldWithARangeAgreesWithTheExactField) {
  TestGrid m({30, 24, 14}, {0.0f, 0.0f, 0.0f}, 0.2f);
  Rng r(5);
  for (std::size_t i = 0; i < m.observed.size(); ++i) {
    const double u = r();
    m.set(i, u < 0.03 ? CellClass::Unknown : u < 0.06 ? CellClass::Occupied : CellClass::Free);
  }
  const DistanceField exact = obstacle_distance(m.view(), rt::ThreadBudget(2), 2.0f);
  DistanceField near;
  std::vector<std::uint8_t> scratch;
  obstacle_distance(m.view(), rt::ThreadBudget(2), near, scratch, 2.0f, 0.85f);
  EXPECT_FLOAT_EQ(near.exact_up_to_m, 1.0f);  // 0.85 m rounds up to 5 cells of 0.2 m
  EXPECT_TRUE(std::isinf(exact.exact_up_to_m));
  for (std::size_t i = 0; i < exact.distance_m.size(); ++i) {
    if (exact.distance_m[i] <= near.exact_up_to_m)
      ASSERT_EQ(near.distance_m[i], exact.distance_m[i]) << i;
    else
      ASSERT_GT(near.distance_m[i], near.exact_up_to_m) << i;
  }
}

TEST(DistanceTransform, MatchesScipyDistanceTransformEdt) {
  // scipy.ndimage.distance_transform_edt gives the distance to the nearest zero: pass it the
  // complement of the sites, in (z, y, x) C order, which is gmmx's linear order.
  const Eigen::Vector3i dims(40, 30, 20);
  Rng r(2);
  const auto sites = random_sites(dims, 0.01, r);
  const std::string dir = test::temp_dir("edt_scipy");
  {
    std::ofstream f(dir + "/sites.bin", std::ios::binary);
    f.write(reinterpret_cast<const char*>(sites.data()), static_cast<std::streamsize>(sites.size()));
  }
  const std::string script =
      "import numpy as np, scipy.ndimage as nd\n"
      "s = np.fromfile('" + dir + "/sites.bin', dtype=np.uint8).reshape(20, 30, 40)\n"
      "nd.distance_transform_edt(s == 0).astype(np.float64).tofile('" + dir + "/edt.bin')\n";
  {
    std::ofstream f(dir + "/edt.py");
    f << script;
  }
  std::string out;
  const int rc = test::run_command(std::string(GMMX_PYTHON) + " " + dir + "/edt.py 2>&1", &out);
  if (rc != 0) GTEST_SKIP() << "scipy is unavailable (" << out << ")";
  std::vector<double> scipy(sites.size());
  {
    std::ifstream f(dir + "/edt.bin", std::ios::binary);
    f.read(reinterpret_cast<char*>(scipy.data()), static_cast<std::streamsize>(scipy.size() * sizeof(double)));
    ASSERT_TRUE(f) << "scipy output truncated";
  }
  std::vector<float> got(sites.size());
  squared_distance_transform(sites.data(), dims, got.data(), rt::ThreadBudget(2));
  for (std::size_t i = 0; i < got.size(); ++i)
    ASSERT_NEAR(std::sqrt(static_cast<double>(got[i])), scipy[i], 1e-6 * (1.0 + scipy[i])) << i;
}

TEST(DistanceTransform, RejectsBadInput) {
  const rt::ThreadBudget budget(1);
  std::vector<std::uint8_t> s(8, 0);
  std::vector<float> out(8);
  EXPECT_THROW(squared_distance_transform(s.data(), {0, 2, 2}, out.data(), budget), std::invalid_argument);
  EXPECT_THROW(squared_distance_transform(nullptr, {2, 2, 2}, out.data(), budget), std::invalid_argument);
}

/// A random map: unknown, free, occupied cells in blobs-free random mix (one draw per cell).
TestGrid random_map(const Eigen::Vector3i& dims, double p_unknown, double p_occupied, Rng& r) {
  TestGrid m(dims, {-1.0f, 2.0f, 0.5f}, 0.25f);
  m.fill(CellClass::Free);
  for (std::size_t i = 0; i < m.spec.cell_count(); ++i) {
    const double u = r();
    if (u < p_unknown) m.set(i, CellClass::Unknown);
    else if (u < p_unknown + p_occupied) m.set(i, CellClass::Occupied);
  }
  return m;
}

TEST(ObstacleDistance, IsTheEdtOfOccupiedOrUnknownCellsInMetres) {
  Rng r(3);
  const TestGrid m = random_map({15, 12, 9}, 0.03, 0.03, r);
  const auto field = obstacle_distance(m.view(), rt::ThreadBudget(2));
  std::vector<std::uint8_t> sites(m.spec.cell_count());
  for (std::size_t i = 0; i < sites.size(); ++i) sites[i] = m.view().classify(i) != CellClass::Free;
  const auto ref = reference::squared_distance_brute(sites, m.spec.dims);
  for (std::size_t i = 0; i < sites.size(); ++i) {
    const double expect = std::sqrt(ref[i]) * static_cast<double>(m.spec.resolution_m);
    ASSERT_NEAR(field.at(i), expect, kMetreRelTol * (1.0 + expect)) << i;
  }
  EXPECT_TRUE(std::isinf(field.at_world({100.0f, 0.0f, 0.0f})));
  EXPECT_FLOAT_EQ(field.at_world(m.spec.center_of(3, 4, 5)), field.at(m.spec.linear(3, 4, 5)));
}

TEST(Frontiers, MaskAndFieldsMatchBruteForce) {
  Rng r(4);
  for (int trial = 0; trial < 4; ++trial) {
    const TestGrid m = random_map({14, 11, 8}, 0.15 + 0.1 * trial, 0.1, r);
    const GridView v = m.view();
    Box bounds;
    bounds.min = m.spec.origin_m + Eigen::Vector3f(0.6f, 0.3f, 0.0f);
    bounds.max = m.spec.max_corner() - Eigen::Vector3f(0.8f, 0.0f, 0.4f);
    const rt::ThreadBudget budget(2);
    const auto mask = frontier_mask(v, bounds, budget);
    ASSERT_EQ(mask, reference::frontier_mask_brute(v, bounds)) << trial;
    ASSERT_GT(std::count(mask.begin(), mask.end(), 1), 0);
    // Euclidean frontier field
    const auto euclid = site_distance(v, mask, FrontierMetric::Euclidean, budget);
    const auto ref2 = reference::squared_distance_brute(mask, m.spec.dims);
    for (std::size_t i = 0; i < mask.size(); ++i) {
      const double e = std::sqrt(ref2[i]) * static_cast<double>(m.spec.resolution_m);
      ASSERT_NEAR(euclid.at(i), e, kMetreRelTol * (1.0 + e));
    }
    // Geodesic frontier field
    const auto geo = site_distance(v, mask, FrontierMetric::Geodesic, budget);
    const auto ref_geo = reference::geodesic_bellman_ford(v, mask);
    for (std::size_t i = 0; i < mask.size(); ++i) {
      if (std::isinf(ref_geo[i])) {
        ASSERT_TRUE(std::isinf(geo.at(i))) << i;
      } else {
        ASSERT_NEAR(geo.at(i), ref_geo[i], kGeodesicTol) << i;
        ASSERT_GE(geo.at(i) + 1e-5f, euclid.at(i));  // a path is never shorter than the straight line
      }
    }
  }
}

TEST(Frontiers, QueriedDistancesEqualTheFieldAtTheQueryCells) {
  Rng r(7);
  const TestGrid m = random_map({16, 13, 9}, 0.2, 0.1, r);
  const GridView v = m.view();
  const rt::ThreadBudget budget(2);
  const auto mask = frontier_mask(v, {m.spec.origin_m, m.spec.max_corner()}, budget);
  std::vector<Eigen::Vector3f> queries;
  for (int k = 0; k < 40; ++k) {
    const Eigen::Vector3f u(static_cast<float>(r()), static_cast<float>(r()), static_cast<float>(r()));
    queries.push_back(m.spec.origin_m + (m.spec.max_corner() - m.spec.origin_m).cwiseProduct(u * 1.2f - Eigen::Vector3f::Constant(0.1f)));
  }
  for (auto metric : {FrontierMetric::Euclidean, FrontierMetric::Geodesic}) {
    const auto field = site_distance(v, mask, metric, budget);
    const auto at = site_distance_at(v, mask, metric, queries, budget);
    ASSERT_EQ(at.size(), queries.size());
    int inside = 0;
    for (std::size_t k = 0; k < queries.size(); ++k) {
      const float expect = field.at_world(queries[k]);
      if (std::isinf(expect)) {
        EXPECT_TRUE(std::isinf(at[k])) << k;
      } else {
        EXPECT_FLOAT_EQ(at[k], expect) << k;
        ++inside;
      }
    }
    EXPECT_GT(inside, 10);
  }
}

TEST(Frontiers, GridEdgeIsNotAFrontierAndBoundsRestrict) {
  Rng r(5);
  TestGrid m = random_map({10, 10, 6}, 0.0, 0.0, r);  // all known free: no frontier at all
  const Box everywhere{m.spec.origin_m - Eigen::Vector3f::Constant(1), m.spec.max_corner() + Eigen::Vector3f::Constant(1)};
  const rt::ThreadBudget budget(1);
  auto mask = frontier_mask(m.view(), everywhere, budget);
  EXPECT_EQ(std::count(mask.begin(), mask.end(), 1), 0);
  const auto field = site_distance(m.view(), mask, FrontierMetric::Euclidean, budget);
  EXPECT_TRUE(std::isinf(field.at(0)));
  m.observed[m.spec.linear(5, 5, 3)] = 0;  // one unknown cell: its 6 free neighbours are frontiers
  mask = frontier_mask(m.view(), everywhere, budget);
  EXPECT_EQ(std::count(mask.begin(), mask.end(), 1), 6);
  const Box elsewhere{m.spec.origin_m, m.spec.origin_m + Eigen::Vector3f::Constant(0.5f)};
  mask = frontier_mask(m.view(), elsewhere, budget);
  EXPECT_EQ(std::count(mask.begin(), mask.end(), 1), 0);
}

TEST(Frontiers, GeodesicDistanceDoesNotPassThroughWalls) {
  // A free slab split by an occupied wall at x = 10 with a gap at y >= 16; the frontier is on the far
  // side. Across the wall the Euclidean distance is short; the geodesic one goes around.
  Rng r(6);
  TestGrid m = random_map({21, 20, 3}, 0.0, 0.0, r);
  for (int z = 0; z < 3; ++z)
    for (int y = 0; y < 16; ++y) m.log_odds[m.spec.linear(10, y, z)] = 2.0f;
  for (int z = 0; z < 3; ++z)
    for (int y = 0; y < 20; ++y) m.observed[m.spec.linear(20, y, z)] = 0;  // unknown column at x = 20
  const Box all{m.spec.origin_m, m.spec.max_corner()};
  const rt::ThreadBudget budget(1);
  const auto mask = frontier_mask(m.view(), all, budget);
  const auto eu = site_distance(m.view(), mask, FrontierMetric::Euclidean, budget);
  const auto geo = site_distance(m.view(), mask, FrontierMetric::Geodesic, budget);
  const std::size_t probe = m.spec.linear(9, 2, 1);
  EXPECT_NEAR(eu.at(probe), 10 * 0.25, 1e-5);
  EXPECT_GT(geo.at(probe), eu.at(probe) + 1.5f);  // around the wall end at y = 16
  EXPECT_TRUE(std::isinf(geo.at(m.spec.linear(10, 2, 1))));  // an occupied cell
}

}  // namespace
}  // namespace gmmx::planner
