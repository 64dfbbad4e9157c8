// The global frontier memory (pipeline/planner/frontier_memory.h): the coarse fold of the local grid,
// the frontier set, the geodesic distance and the give-up rule against brute-force references; the
// sparse memory against the dense reference (tests/reference/frontier_memory_reference.h) over random
// fold sequences with give-ups; its memory on kilometre bounds and its memory limit; and the planner
// following a remembered frontier once its local grid has none. The A* queue (monotone_queue.h)
// against a binary heap.
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <queue>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <Random123/philox.h>
#include <gtest/gtest.h>

#include "reference/frontier_memory_reference.h"
#include "pipeline/planner/frontier_memory.h"
#include "pipeline/planner/monotone_queue.h"
#include "pipeline/planner/planner.h"
#include "runtime/runtime.h"
#include "support/test_grid.h"

namespace gmmx::planner {
namespace {

std::uint32_t philox_u32(std::uint32_t seed, std::uint32_t i) {
  r123::Philox4x32 gen;
  return gen({{i, 0, 0, 0}}, {{seed, 0}})[0];
}

/// A local grid of random classes (unknown 40%, free 45%, occupied 15%) not aligned with the coarse
/// cells (callers keep its cell centres 0.05 m off the coarse faces, away from rounding ties).
TestGrid random_grid(std::uint32_t seed, const Eigen::Vector3f& origin) {
  TestGrid g({30, 25, 20}, origin, 0.2f);
  for (std::size_t i = 0; i < g.spec.cell_count(); ++i) {
    const std::uint32_t u = philox_u32(seed, static_cast<std::uint32_t>(i)) % 100;
    g.set(i, u < 40 ? CellClass::Unknown : u < 85 ? CellClass::Free : CellClass::Occupied);
  }
  return g;
}

const Box kBounds{{-5.0f, -4.0f, -2.0f}, {5.0f, 4.0f, 2.4f}};

/// The memory's states over its whole region as a dense vector (spec().linear() order).
std::vector<std::uint8_t> dense_states(const FrontierMemory& m) {
  const GridSpec& s = m.spec();
  std::vector<std::uint8_t> out(s.cell_count());
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x) out[s.linear(x, y, z)] = m.state_at({x, y, z});
  return out;
}

/// The coarse state a fold of `g` gives coarse cell (x, y, z) of `spec`, by explicit containment:
/// -1 when no observed local cell centre lies in it.
int brute_state(const TestGrid& g, const GridSpec& spec, int x, int y, int z) {
  const Eigen::Vector3f lo = spec.origin_m + spec.resolution_m * Eigen::Vector3f(float(x), float(y), float(z));
  const Eigen::Vector3f hi = lo + Eigen::Vector3f::Constant(spec.resolution_m);
  int nf = 0, no = 0;
  for (int k = 0; k < g.spec.dims.z(); ++k)
    for (int j = 0; j < g.spec.dims.y(); ++j)
      for (int i = 0; i < g.spec.dims.x(); ++i) {
        const Eigen::Vector3f c = g.spec.center_of(i, j, k);
        if (!((c.array() >= lo.array()).all() && (c.array() < hi.array()).all())) continue;
        const std::size_t l = g.spec.linear(i, j, k);
        if (!g.observed[l]) continue;
        if (g.log_odds[l] > 0.0f)
          ++no;
        else
          ++nf;
      }
  if (nf + no == 0) return -1;
  return no == 0 ? FrontierMemory::kFree : nf >= no ? FrontierMemory::kMixed : FrontierMemory::kOccupied;
}

TEST(MonotoneQueue, PopsInTheOrderOfABinaryHeapByKeyThenTie) {
  // Keys on a coarse lattice (many equal keys, broken by the tie), mostly at or above the last one
  // popped, as A* pushes them, and now and then below it; the reference is a binary heap by
  // (key, tie), which is what the frontier memory's search used before.
  using Item = MonotoneQueue<int>::Item;
  auto greater = [](const Item& a, const Item& b) { return a.key > b.key || (a.key == b.key && a.tie > b.tie); };
  for (std::uint32_t seed = 1; seed <= 20; ++seed) {
    MonotoneQueue<int> queue;
    std::priority_queue<Item, std::vector<Item>, decltype(greater)> reference(greater);
    double last = 0.0;
    int id = 0;
    for (std::uint32_t step = 0; step < 4000; ++step) {
      const std::uint32_t u = philox_u32(seed, step);
      if (u % 3 != 0 || reference.empty()) {
        const double offset = static_cast<double>((u >> 8) % 64) * 0.125;
        const double key = (u >> 4) % 16 == 0 ? std::max(0.0, last - offset) : last + offset;
        const std::uint64_t tie = (u >> 16) % 50;
        queue.push(key, tie, id);
        reference.push(Item{key, tie, id});
        ++id;
      } else {
        const Item want = reference.top();
        reference.pop();
        const Item got = queue.pop();
        ASSERT_EQ(got.key, want.key) << "seed " << seed << " step " << step;
        ASSERT_EQ(got.tie, want.tie) << "seed " << seed << " step " << step;
        last = got.key;
      }
      ASSERT_EQ(queue.size(), reference.size());
    }
    while (!reference.empty()) {
      ASSERT_EQ(queue.pop().key, reference.top().key);
      reference.pop();
    }
    EXPECT_TRUE(queue.empty());
  }
  MonotoneQueue<int> queue;
  EXPECT_THROW(queue.push(-1.0, 0, 0), std::invalid_argument);
  EXPECT_THROW(queue.push(std::nan(""), 0, 0), std::invalid_argument);
  queue.push(-0.0, 1, 7);
  queue.push(0.0, 0, 8);
  EXPECT_EQ(queue.pop().value, 8);  // -0.0 and +0.0 are one key: the tie decides
}

TEST(FrontierMemory, FoldMatchesBruteForceAndNewerObservationsOverwrite) {
  FrontierMemory m;
  const TestGrid a = random_grid(1, {-3.95f, -2.75f, -1.35f});
  m.update(a.view(), kBounds);
  const GridSpec& s = m.spec();
  ASSERT_EQ(s.dims, Eigen::Vector3i(35, 30, 11));  // the bounds plus the default 2 m horizontal margin, at 0.4 m
  std::vector<std::uint8_t> expect(s.cell_count(), FrontierMemory::kUnknown);
  std::size_t known = 0;
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x) {
        const int b = brute_state(a, s, x, y, z);
        if (b >= 0) {
          expect[s.linear(x, y, z)] = static_cast<std::uint8_t>(b);
          ++known;
        }
      }
  EXPECT_GT(known, 500u);
  EXPECT_EQ(dense_states(m), expect);

  // A second grid, overlapping the first: cells it observes take its classes, the rest keep theirs.
  const TestGrid b = random_grid(2, {-2.15f, -3.35f, -0.95f});
  m.update(b.view(), kBounds);
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x) {
        const int nb = brute_state(b, s, x, y, z);
        if (nb >= 0) expect[s.linear(x, y, z)] = static_cast<std::uint8_t>(nb);
      }
  EXPECT_EQ(dense_states(m), expect);
}

TEST(FrontierMemory, FrontiersAreFreeCellsWithAnUnknownFaceNeighbourBothInsideTheBounds) {
  for (const bool horizontal_only : {true, false}) {
  FrontierMemoryConfig cfg;
  cfg.horizontal_only = horizontal_only;
  FrontierMemory m(cfg);
  const TestGrid a = random_grid(3, {-4.5f, -3.5f, -1.5f});
  m.update(a.view(), kBounds);
  const GridSpec& s = m.spec();
  const auto st = dense_states(m);
  std::vector<std::size_t> expect;
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x) {
        if (st[s.linear(x, y, z)] != FrontierMemory::kFree || !kBounds.contains(s.center_of(x, y, z))) continue;
        bool frontier = false;
        const int d[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
        for (const auto& o : d) {
          if (horizontal_only && o[2] != 0) continue;
          const int nx = x + o[0], ny = y + o[1], nz = z + o[2];
          if (nx < 0 || ny < 0 || nz < 0 || nx >= s.dims.x() || ny >= s.dims.y() || nz >= s.dims.z()) continue;
          frontier = frontier || (st[s.linear(nx, ny, nz)] == FrontierMemory::kUnknown && kBounds.contains(s.center_of(nx, ny, nz)));
        }
        if (frontier) expect.push_back(s.linear(x, y, z));
      }
  EXPECT_GT(expect.size(), 50u);
  EXPECT_EQ(m.frontiers(), expect) << "horizontal_only " << horizontal_only;
  }
}

bool passable(std::uint8_t s) { return s == FrontierMemory::kFree || s == FrontierMemory::kMixed; }

/// Reference geodesic distance from `sources` (spec().linear() indices): Bellman-Ford relaxation to
/// a fixed point over the same graph.
std::vector<double> brute_distance(const FrontierMemory& m, double wall_factor, const std::vector<std::size_t>& sources) {
  const GridSpec& s = m.spec();
  const auto st = dense_states(m);
  const std::size_t n = s.cell_count();
  auto wall = [&](int x, int y, int z) {
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
          if (s.in_bounds(x + dx, y + dy, z + dz) && st[s.linear(x + dx, y + dy, z + dz)] != FrontierMemory::kUnknown &&
              !(st[s.linear(x + dx, y + dy, z + dz)] == FrontierMemory::kFree))
            return true;
    return false;
  };
  std::vector<double> d(n, std::numeric_limits<double>::infinity());
  for (std::size_t f : sources) d[f] = 0.0;
  for (bool changed = true; changed;) {
    changed = false;
    for (int z = 0; z < s.dims.z(); ++z)
      for (int y = 0; y < s.dims.y(); ++y)
        for (int x = 0; x < s.dims.x(); ++x) {
          const std::size_t i = s.linear(x, y, z);
          if (!passable(st[i])) continue;
          const double into = wall(x, y, z) ? wall_factor : 1.0;
          for (int dz = -1; dz <= 1; ++dz)
            for (int dy = -1; dy <= 1; ++dy)
              for (int dx = -1; dx <= 1; ++dx) {
                if ((dx | dy | dz) == 0 || !s.in_bounds(x + dx, y + dy, z + dz)) continue;
                const double from = d[s.linear(x + dx, y + dy, z + dz)];
                const double c = from + into * double(s.resolution_m) * std::sqrt(double(dx * dx + dy * dy + dz * dz));
                if (c < d[i] - 1e-12) {
                  d[i] = c;
                  changed = true;
                }
              }
        }
  }
  return d;
}

/// From every live frontier.
std::vector<double> brute_distance(const FrontierMemory& m, double wall_factor) {
  return brute_distance(m, wall_factor, m.frontiers());
}

TEST(FrontierMemory, GeodesicDistanceMatchesBruteForceRelaxation) {
  for (const double factor : {1.0, 3.0}) {
    FrontierMemoryConfig cfg;
    cfg.wall_cost_factor = factor;
    FrontierMemory m(cfg);
    const TestGrid a = random_grid(4, {-4.9f, -3.9f, -1.9f});
    m.update(a.view(), kBounds);
    const GridSpec& s = m.spec();
    const std::vector<double> ref = brute_distance(m, factor);
    const auto st = dense_states(m);
    std::vector<Eigen::Vector3f> queries;
    std::vector<double> expect;
    const double res = s.resolution_m;
    const double step[4] = {0.0, res, res * std::sqrt(2.0), res * std::sqrt(3.0)};
    for (std::uint32_t q = 0; q < 60; ++q) {
      const float u = float(philox_u32(10, 3 * q) % 10000) / 10000.0f;
      const float v = float(philox_u32(10, 3 * q + 1) % 10000) / 10000.0f;
      const float w = float(philox_u32(10, 3 * q + 2) % 10000) / 10000.0f;
      const Eigen::Vector3f p = kBounds.min + (kBounds.max - kBounds.min).cwiseProduct(Eigen::Vector3f(u, v, w));
      queries.push_back(p);
      const Eigen::Vector3i c = s.cell_of(p);
      const std::size_t i = s.linear(c.x(), c.y(), c.z());
      double e = std::numeric_limits<double>::infinity();
      if (passable(st[i])) {
        e = ref[i];
      } else {  // the best passable 26-neighbour plus the step to it
        for (int dz = -1; dz <= 1; ++dz)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              const int order = std::abs(dx) + std::abs(dy) + std::abs(dz);
              if (order == 0 || !s.in_bounds(c.x() + dx, c.y() + dy, c.z() + dz)) continue;
              const std::size_t j = s.linear(c.x() + dx, c.y() + dy, c.z() + dz);
              if (passable(st[j])) e = std::min(e, ref[j] + step[order]);
            }
      }
      expect.push_back(e);
    }
    queries.push_back({100.0f, 0.0f, 0.0f});  // outside the region
    expect.push_back(std::numeric_limits<double>::infinity());
    const std::vector<float> got = m.distance_at(queries);
    ASSERT_EQ(got.size(), expect.size());
    int finite = 0;
    for (std::size_t q = 0; q < got.size(); ++q) {
      if (std::isinf(expect[q])) {
        EXPECT_TRUE(std::isinf(got[q])) << "query " << q;
      } else {
        ++finite;
        EXPECT_NEAR(got[q], expect[q], 1e-4 * (1.0 + expect[q])) << "query " << q << " factor " << factor;
      }
    }
    EXPECT_GT(finite, 20);
  }
}

TEST(FrontierMemory, NearestFrontierIsOneAtTheBruteForceMinimumDistance) {
  // The nearest-frontier planner's target: for start cells in free space, the frontier the memory
  // names must be live and as far from the start (its own single-source reference distance) as the
  // nearest of all frontiers (the multi-source reference); ties may name any of the nearest.
  int checked = 0;
  for (const std::uint32_t seed : {21u, 22u, 23u}) {
    FrontierMemory m;
    const TestGrid a = random_grid(seed, {-4.9f, -3.9f, -1.9f});
    m.update(a.view(), kBounds);
    const GridSpec& s = m.spec();
    const auto st = dense_states(m);
    const std::vector<double> ref = brute_distance(m, m.config().wall_cost_factor);
    const std::vector<std::size_t> live = m.frontiers();
    int here = 0;
    for (std::uint32_t q = 0; q < 400 && here < 12; ++q) {
      const std::size_t i = philox_u32(seed + 100, q) % s.cell_count();
      if (st[i] != FrontierMemory::kFree || !std::isfinite(ref[i]) || ref[i] < 1.0) continue;
      const Eigen::Vector3i c = s.cell_coords(i);
      const float d = m.distance_at({s.center_of(c.x(), c.y(), c.z())})[0];
      ASSERT_NEAR(d, ref[i], 1e-4 * (1.0 + ref[i]));
      const std::optional<Eigen::Vector3i> f = m.nearest_frontier();
      ASSERT_TRUE(f.has_value());
      const std::size_t fi = s.linear(f->x(), f->y(), f->z());
      ASSERT_TRUE(std::binary_search(live.begin(), live.end(), fi)) << "not a live frontier";
      const std::vector<double> from_f = brute_distance(m, m.config().wall_cost_factor, {fi});
      EXPECT_NEAR(from_f[i], ref[i], 1e-4 * (1.0 + ref[i])) << "seed " << seed << " query " << q;
      ++here;
    }
    checked += here;
    // Nothing reachable: no nearest frontier.
    m.distance_at({{100.0f, 0.0f, 0.0f}});
    EXPECT_FALSE(m.nearest_frontier().has_value());
  }
  EXPECT_GE(checked, 30);
}

TEST(FrontierMemory, FrontiersTheVehicleStaysNearAreGivenUpAndDroppedFromTheLocalMask) {
  FrontierMemoryConfig cfg;
  cfg.give_up_rounds = 3;
  cfg.give_up_radius_m = 1.0;
  FrontierMemory m(cfg);
  const TestGrid a = random_grid(5, {-4.0f, -3.0f, -1.5f});
  m.update(a.view(), kBounds);
  const Eigen::Vector3f p(1.8f, 0.2f, 0.3f);  // by the grid's +x face: frontiers toward the unseen space beyond
  std::vector<std::size_t> near;
  for (std::size_t f : m.frontiers()) {
    const GridSpec& s = m.spec();
    const Eigen::Vector3i c = s.cell_coords(f);
    if ((s.center_of(c.x(), c.y(), c.z()) - p).norm() <= 1.0f) near.push_back(f);
  }
  ASSERT_FALSE(near.empty());
  const std::size_t before = m.frontier_count();
  m.note_position(p);
  m.note_position(p);
  EXPECT_EQ(m.frontier_count(), before);
  EXPECT_EQ(m.given_up_count(), 0u);
  m.note_position(p);
  EXPECT_EQ(m.given_up_count(), near.size());
  EXPECT_EQ(m.frontier_count(), before - near.size());
  const std::vector<std::size_t> live = m.frontiers();
  for (std::size_t f : near) EXPECT_FALSE(std::binary_search(live.begin(), live.end(), f));
  // A refold does not bring them back.
  m.update(a.view(), kBounds);
  EXPECT_EQ(m.frontier_count(), before - near.size());

  // Local frontier cells inside given-up coarse cells are dropped, the others kept.
  std::vector<std::uint8_t> mask(a.spec.cell_count(), 1);
  m.drop_given_up(a.spec, mask);
  const GridSpec& s = m.spec();
  for (int z = 0; z < a.spec.dims.z(); ++z)
    for (int y = 0; y < a.spec.dims.y(); ++y)
      for (int x = 0; x < a.spec.dims.x(); ++x) {
        const Eigen::Vector3i c = s.cell_of(a.spec.center_of(x, y, z));
        const bool dead = s.in_bounds(c.x(), c.y(), c.z()) &&
                          std::find(near.begin(), near.end(), s.linear(c.x(), c.y(), c.z())) != near.end();
        EXPECT_EQ(mask[a.spec.linear(x, y, z)], dead ? 0 : 1);
      }
}

TEST(FrontierMemory, ObservabilityRuleGivesUpFrontiersLongInViewAndKeepsTheOthers) {
  // A known room x in [-4, 4), y in [-3, 3), z in [-1, 1) walled in, with unknown space beyond a
  // doorway in its +x wall (y in [-0.6, 0.6)) and a closet behind the -y wall whose door is shut.
  TestGrid g({60, 50, 20}, {-6.0f, -5.0f, -2.0f}, 0.2f);
  g.fill(CellClass::Occupied);
  g.paint({-4.0f, -3.0f, -1.0f}, {4.0f, 3.0f, 1.0f}, CellClass::Free);
  g.paint({4.0f, -0.6f, -1.0f}, {6.0f, 0.6f, 1.0f}, CellClass::Unknown);   // beyond the doorway
  g.paint({-1.0f, -5.0f, -1.0f}, {1.0f, -3.4f, 1.0f}, CellClass::Free);    // the closet, seen earlier ...
  g.paint({-1.0f, -4.2f, -1.0f}, {1.0f, -3.4f, 1.0f}, CellClass::Unknown); // ... its near part not
  const Box bounds = g.box();
  FrontierMemoryConfig cfg;
  cfg.view_give_up_rounds = 4;
  cfg.give_up_radius_m = 0.0;  // the radius rule out of the way
  FrontierMemory m(cfg);
  m.update(g.view(), bounds);
  const GridSpec& s = m.spec();
  auto centre = [&](std::size_t f) {
    const Eigen::Vector3i c = s.cell_coords(f);
    return s.center_of(c.x(), c.y(), c.z());
  };
  const std::vector<std::size_t> all = m.frontiers();
  ASSERT_FALSE(all.empty());
  // The vehicle at (0.5, 0, 0): every frontier by the doorway (x ~ 3.8) is about 3.3 m away, inside
  // 5 m and within +-15 deg; those in the closet, 4.4 m away, lie behind its occupied wall.
  const Eigen::Vector3f p(0.5f, 0.0f, 0.0f);
  std::vector<std::size_t> expect_kept;
  for (std::size_t f : all) {
    const Eigen::Vector3f c = centre(f);
    const Eigen::Vector3f d = c - p;
    const bool level = std::abs(d.z()) - 0.2f <= d.head<2>().norm() * std::tan(0.2617994f);
    const bool doorway = c.x() > 3.0f;
    EXPECT_EQ(m.in_view(p, s.cell_coords(f)), doorway && level && d.norm() <= 5.0f) << c.transpose();
    if (!(doorway && level && d.norm() <= 5.0f)) expect_kept.push_back(f);
  }
  EXPECT_LT(expect_kept.size(), all.size());
  for (std::size_t f : all) {
    if (centre(f).y() < -3.0f) {
      EXPECT_FALSE(m.in_view(p, s.cell_coords(f))) << "behind the wall: " << centre(f).transpose();
    }
  }
  // Steeply below the vehicle (1.5 m down, 0.8 m off): outside the +-15 deg; 5.5 m away: out of range.
  EXPECT_FALSE(m.in_view({3.0f, 0.0f, 0.8f}, s.cell_of({3.8f, 0.0f, -0.6f})));
  EXPECT_TRUE(m.in_view({3.0f, 0.0f, -0.6f}, s.cell_of({3.8f, 0.0f, -0.6f})));
  EXPECT_FALSE(m.in_view({-1.7f, 0.0f, 0.2f}, s.cell_of({3.8f, 0.0f, 0.2f})));
  for (int r = 0; r < 3; ++r) m.note_position(p);
  EXPECT_EQ(m.given_up_count(), 0u) << "three views of four";
  m.note_position(p);
  EXPECT_EQ(m.frontiers(), expect_kept);
  EXPECT_EQ(m.given_up_count(), all.size() - expect_kept.size());
  // Off: nothing is given up however often a frontier is in view.
  FrontierMemoryConfig off = cfg;
  off.view_give_up_rounds = 0;
  FrontierMemory o(off);
  o.update(g.view(), bounds);
  for (int r = 0; r < 50; ++r) o.note_position(p);
  EXPECT_EQ(o.given_up_count(), 0u);
  cfg.view_give_up_rounds = -1;
  EXPECT_THROW(FrontierMemory{cfg}, std::invalid_argument);
}

TEST(FrontierMemory, StallRuleGivesUpTheFrontierTheVehicleMakesNoProgressToward) {
  FrontierMemoryConfig cfg;
  cfg.stall_rounds = 4;
  cfg.stall_progress_m = 0.5;
  cfg.give_up_radius_m = 1.0;
  FrontierMemory m(cfg);
  const TestGrid a = random_grid(6, {-4.0f, -3.0f, -1.5f});
  m.update(a.view(), kBounds);
  const std::size_t before = m.frontier_count();
  const Eigen::Vector3f p(0.1f, 0.2f, 0.3f);
  // Progress: the distance falls by more than stall_progress_m every round, nothing is given up.
  for (int r = 0; r < 10; ++r) m.note_progress(20.0 - r);
  EXPECT_EQ(m.given_up_count(), 0u);
  // The real distance from p, unchanged round after round: given up on the stall_rounds-th
  // non-improving round after the first (which sets the reference).
  const float d = m.distance_at({p})[0];
  ASSERT_TRUE(std::isfinite(d));
  m.note_progress(1e9);  // a new reference is only set by a finite distance ...
  m.note_progress(std::numeric_limits<double>::infinity());  // ... +inf resets the count
  for (int r = 0; r < 4; ++r) {
    m.distance_at({p});
    m.note_progress(d);
    EXPECT_EQ(m.given_up_count(), 0u) << "round " << r;
  }
  m.distance_at({p});
  m.note_progress(d);
  ASSERT_GT(m.given_up_count(), 0u);
  EXPECT_EQ(m.frontier_count(), before - m.given_up_count());
  // No frontier is nearer than before (one as near may remain: equidistant ones elsewhere).
  EXPECT_GE(m.distance_at({p})[0], d);
}

TEST(FrontierMemory, RejectsBadConfigurationAndBounds) {
  FrontierMemoryConfig c;
  c.resolution_m = 0.0;
  EXPECT_THROW(FrontierMemory{c}, std::invalid_argument);
  c = {};
  c.wall_cost_factor = 0.5;
  EXPECT_THROW(FrontierMemory{c}, std::invalid_argument);
  c = {};
  c.give_up_rounds = 0;
  EXPECT_THROW(FrontierMemory{c}, std::invalid_argument);
  c = {};
  c.stall_rounds = 0;
  EXPECT_THROW(FrontierMemory{c}, std::invalid_argument);
  FrontierMemory m;
  EXPECT_THROW(m.reset(Box{{0, 0, 0}, {0, 1, 1}}), std::invalid_argument);
  EXPECT_THROW(m.reset(Box{{0, 0, 0}, {std::numeric_limits<float>::infinity(), 1, 1}}), std::invalid_argument);
  EXPECT_THROW(m.reset(Box{{0, 0, 0}, {1e6f, 1.0f, 1.0f}}), std::invalid_argument);  // > 2^20 cells along x
  EXPECT_NO_THROW(m.reset(Box{{0, 0, 0}, {1e4f, 1e4f, 1e4f}}));  // 25000^3 cells, none stored
  EXPECT_EQ(m.block_count(), 0u);
  EXPECT_TRUE(m.distance_at({{0, 0, 0}}).size() == 1 && std::isinf(m.distance_at({{0, 0, 0}})[0]));
}

/// A local grid of random classes with the unknown and occupied shares drawn per seed (unknown 10-50%,
/// occupied 2-20%), so that some folds leave long passable stretches and others clutter.
TestGrid random_mix(std::uint32_t seed, const Eigen::Vector3f& origin) {
  TestGrid g({30, 25, 20}, origin, 0.2f);
  const std::uint32_t unknown = 10 + philox_u32(seed, 1u << 30) % 41, occupied = 2 + philox_u32(seed, (1u << 30) + 1) % 19;
  for (std::size_t i = 0; i < g.spec.cell_count(); ++i) {
    const std::uint32_t u = philox_u32(seed, static_cast<std::uint32_t>(i)) % 100;
    g.set(i, u < unknown ? CellClass::Unknown : u < 100 - occupied ? CellClass::Free : CellClass::Occupied);
  }
  return g;
}

float uniform(std::uint32_t seed, std::uint32_t i) { return static_cast<float>(philox_u32(seed, i) % 100000) / 100000.0f; }

Eigen::Vector3f random_point(std::uint32_t seed, std::uint32_t i, const Box& box) {
  const Eigen::Vector3f u(uniform(seed, 3 * i), uniform(seed, 3 * i + 1), uniform(seed, 3 * i + 2));
  return box.min + box.size().cwiseProduct(u);
}

/// States, given-up flags, frontier sets and counts of the sparse memory and the dense reference.
void expect_same(const FrontierMemory& m, const reference::DenseFrontierMemory& d, const std::string& where) {
  const GridSpec& s = m.spec();
  ASSERT_EQ(s.dims, d.spec().dims) << where;
  ASSERT_EQ(s.origin_m, d.spec().origin_m) << where;
  ASSERT_EQ(dense_states(m), d.states()) << where;
  std::size_t given_up_differ = 0;
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x)
        given_up_differ += m.given_up_at({x, y, z}) != (d.given_up()[s.linear(x, y, z)] != 0);
  EXPECT_EQ(given_up_differ, 0u) << where;
  EXPECT_EQ(m.frontiers(), d.frontiers()) << where;
  EXPECT_EQ(m.frontier_count(), d.frontier_count()) << where;
  EXPECT_EQ(m.given_up_count(), d.given_up_count()) << where;
}

/// Exactly equal distances (+inf where the other is +inf).
void expect_same_distances(const std::vector<float>& a, const std::vector<float>& b, const std::string& where) {
  ASSERT_EQ(a.size(), b.size()) << where;
  for (std::size_t q = 0; q < a.size(); ++q) EXPECT_EQ(a[q], b[q]) << where << " query " << q;
}

TEST(FrontierMemory, SparseMatchesTheDenseReferenceOverRandomFoldsWithGiveUps) {
  struct Variant {
    bool horizontal_only, in_margin;
    double margin_z_m, wall_factor;
    int view_rounds;
  };
  std::size_t given_up = 0, finite = 0, finite_home = 0;
  std::uint32_t seed = 100;
  for (const Variant v : {Variant{true, false, 0.0, 3.0, 0}, Variant{false, false, 0.8, 1.0, 3}, Variant{true, true, 0.4, 3.0, 2}}) {
    FrontierMemoryConfig cfg;
    cfg.horizontal_only = v.horizontal_only;
    cfg.frontiers_in_margin = v.in_margin;
    cfg.margin_z_m = v.margin_z_m;
    cfg.wall_cost_factor = v.wall_factor;
    cfg.give_up_rounds = 2;
    cfg.give_up_radius_m = 1.0;
    cfg.stall_rounds = 3;
    cfg.view_give_up_rounds = v.view_rounds;
    cfg.view_range_m = 3.0;
    FrontierMemory m(cfg);
    reference::DenseFrontierMemory d(cfg);
    // The vehicle: a random walk inside the bounds.
    Eigen::Vector3f p = 0.5f * (kBounds.min + kBounds.max);
    const Box reach{kBounds.min - Eigen::Vector3f(3.0f, 3.0f, 2.0f), kBounds.max - Eigen::Vector3f(3.0f, 2.0f, 1.0f)};
    for (int round = 0; round < 16; ++round) {
      ++seed;
      const std::string where = "variant " + std::to_string(seed / 100) + " round " + std::to_string(round);
      const TestGrid g = random_mix(seed, random_point(seed, 1000, reach));  // partly outside the region at times
      m.update(g.view(), kBounds);
      d.update(g.view(), kBounds);
      p = (p + 0.4f * (random_point(seed, 1001, Box{{-1, -1, -1}, {1, 1, 1}}))).cwiseMax(kBounds.min).cwiseMin(kBounds.max);
      m.note_position(p);
      d.note_position(p);
      std::vector<Eigen::Vector3f> queries{p};
      for (std::uint32_t q = 0; q < 40; ++q) queries.push_back(random_point(seed, 2000 + q, Box{kBounds.min - Eigen::Vector3f::Constant(2.5f), kBounds.max + Eigen::Vector3f::Constant(2.5f)}));
      const std::vector<float> a = m.distance_at(queries), b = d.distance_at(queries);
      expect_same_distances(a, b, where);
      for (float x : a) finite += std::isfinite(x);
      m.note_progress(a[0]);
      d.note_progress(b[0]);
      // Home: a goal in known or unknown space, inside or (every fifth round) outside the region.
      const Eigen::Vector3f goal = round % 5 == 4 ? Eigen::Vector3f(50.0f, 0.0f, 0.0f) : random_point(seed, 3000, kBounds);
      const std::vector<float> ha = m.distance_to(goal, queries), hb = d.distance_to(goal, queries);
      expect_same_distances(ha, hb, where + " home");
      for (float x : ha) finite_home += std::isfinite(x);
      // The stall rule after a distance_to: it follows frontiers only.
      m.note_progress(a[0]);
      d.note_progress(b[0]);
      std::vector<std::uint8_t> ma(g.spec.cell_count(), 1), mb = ma;
      m.drop_given_up(g.spec, ma);
      d.drop_given_up(g.spec, mb);
      EXPECT_EQ(ma, mb) << where;
      expect_same(m, d, where);
      if (::testing::Test::HasFatalFailure()) return;
    }
    given_up += m.given_up_count();
    seed = (seed / 100 + 1) * 100;
  }
  EXPECT_GT(given_up, 10u);
  EXPECT_GT(finite, 200u);
  EXPECT_GT(finite_home, 200u);
}

TEST(FrontierMemory, KilometreBoundsStoreOnlyTheObservedBlocks) {
  const Box huge{{-1000.0f, -1000.0f, -50.0f}, {1000.0f, 1000.0f, 50.0f}};
  FrontierMemory m;
  const TestGrid a = random_grid(7, {-3.95f, -2.75f, -1.35f});
  const TestGrid b = random_grid(8, {700.05f, -400.15f, 10.25f});
  // Reference: the blocks of 8^3 coarse cells that hold an observed local cell centre.
  std::set<std::array<int, 3>> blocks;
  auto add_blocks = [&](const TestGrid& g) {
    for (int z = 0; z < g.spec.dims.z(); ++z)
      for (int y = 0; y < g.spec.dims.y(); ++y)
        for (int x = 0; x < g.spec.dims.x(); ++x) {
          if (!g.observed[g.spec.linear(x, y, z)]) continue;
          const Eigen::Vector3i c = m.spec().cell_of(g.spec.center_of(x, y, z));
          blocks.insert({c.x() >> 3, c.y() >> 3, c.z() >> 3});
        }
  };
  m.update(a.view(), huge);
  const GridSpec& s = m.spec();
  ASSERT_EQ(s.dims, Eigen::Vector3i(5010, 5010, 250));  // 6.3e9 coarse cells
  add_blocks(a);
  EXPECT_EQ(m.block_count(), blocks.size());
  const std::size_t bytes_a = m.memory_bytes(), blocks_a = blocks.size();
  EXPECT_LT(bytes_a, std::size_t{4} << 20);
  const std::size_t frontiers_a = m.frontier_count();
  EXPECT_GT(frontiers_a, 50u);

  m.update(b.view(), huge);
  add_blocks(b);
  EXPECT_EQ(m.block_count(), blocks.size());
  // Memory per block stays what it was: it follows the folded blocks, not the bounds.
  EXPECT_LT(static_cast<double>(m.memory_bytes()) / static_cast<double>(m.block_count()),
            1.5 * static_cast<double>(bytes_a) / static_cast<double>(blocks_a));
  EXPECT_GT(m.frontier_count(), frontiers_a);
  // The fold of the far grid against brute-force containment, on sampled coarse cells around it.
  const Eigen::Vector3i lo = s.cell_of(b.spec.origin_m), hi = s.cell_of(b.spec.max_corner());
  int known = 0;
  for (std::uint32_t k = 0; k < 300; ++k) {
    const Eigen::Vector3i c = lo + Eigen::Vector3i(static_cast<int>(philox_u32(20, 3 * k) % static_cast<std::uint32_t>(hi.x() - lo.x() + 1)),
                                                   static_cast<int>(philox_u32(20, 3 * k + 1) % static_cast<std::uint32_t>(hi.y() - lo.y() + 1)),
                                                   static_cast<int>(philox_u32(20, 3 * k + 2) % static_cast<std::uint32_t>(hi.z() - lo.z() + 1)));
    const int expect = brute_state(b, s, c.x(), c.y(), c.z());
    EXPECT_EQ(static_cast<int>(m.state_at(c)), std::max(expect, 0)) << c.transpose();  // -1: Unknown (0)
    known += expect >= 0;
  }
  EXPECT_GT(known, 100);
  // Distances in both folded places; none across the unknown kilometre between them.
  std::vector<Eigen::Vector3f> queries;
  for (std::uint32_t q = 0; q < 20; ++q) {
    queries.push_back(random_point(21, q, a.box()));
    queries.push_back(random_point(22, q, b.box()));
  }
  const std::vector<float> d = m.distance_at(queries);
  int finite_a = 0, finite_b = 0;
  for (std::size_t q = 0; q < d.size(); ++q) {
    if (!std::isfinite(d[q])) continue;
    (q % 2 == 0 ? finite_a : finite_b) += 1;
    EXPECT_LT(d[q], 20.0f);
  }
  EXPECT_GT(finite_a, 3);
  EXPECT_GT(finite_b, 3);
  const std::vector<float> home = m.distance_to(0.5f * (b.box().min + b.box().max), queries);
  for (std::size_t q = 0; q < home.size(); q += 2) EXPECT_TRUE(std::isinf(home[q])) << "query " << q;
}

TEST(FrontierMemory, AMapBeyondTheMemoryLimitFailsClearlyAndLeavesTheMemoryAsItWas) {
  FrontierMemoryConfig cfg;
  cfg.memory_limit_bytes = 64 * 1024;  // a few blocks
  FrontierMemory m(cfg);
  const TestGrid a = random_grid(9, {-3.95f, -2.75f, -1.35f});
  try {
    m.update(a.view(), kBounds);
    ADD_FAILURE() << "no std::length_error";
  } catch (const std::length_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("FrontierMemory"), std::string::npos) << what;
    EXPECT_NE(what.find("memory limit"), std::string::npos) << what;
  }
  EXPECT_LE(m.memory_bytes(), cfg.memory_limit_bytes);
  EXPECT_EQ(m.frontier_count(), 0u);
  const std::vector<std::uint8_t> st = dense_states(m);
  EXPECT_TRUE(std::all_of(st.begin(), st.end(), [](std::uint8_t x) { return x == FrontierMemory::kUnknown; }));
  cfg.memory_limit_bytes = 0;
  EXPECT_THROW(FrontierMemory{cfg}, std::invalid_argument);
}

/// A T-junction: a known corridor along x (a dead end both ways) and a branch toward +y. An earlier
/// round saw the branch's far end, open toward unexplored space; the current local grid holds the
/// junction only, with no frontier in it.
TEST(FrontierMemory, PlannerFollowsARememberedFrontierWhenTheLocalGridHasNone) {
  const Box bounds{{-8.0f, -8.0f, -2.0f}, {8.0f, 30.0f, 2.0f}};
  // The branch seen earlier: x in [-1.2, 1.2), y in [6, 18) free, walls around; beyond y = 18 the
  // memory has never seen anything.
  TestGrid far({40, 60, 20}, {-4.0f, 6.0f, -2.0f}, 0.2f);
  far.fill(CellClass::Occupied);
  far.paint({-1.2f, 6.0f, -1.0f}, {1.2f, 18.0f, 1.0f}, CellClass::Free);
  // Now: the junction, everything known.
  TestGrid here({80, 80, 20}, {-8.0f, -8.0f, -2.0f}, 0.2f);
  here.fill(CellClass::Occupied);
  here.paint({-6.0f, -1.2f, -1.0f}, {6.0f, 1.2f, 1.0f}, CellClass::Free);
  here.paint({-1.2f, -1.2f, -1.0f}, {1.2f, 8.0f, 1.0f}, CellClass::Free);

  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = 2;
  rt::Runtime runtime(o);
  const State start = State::hover(Eigen::Vector3d(0.0, 0.0, 0.0), 0.0);  // facing +x, along the dead end
  for (const GlobalFrontierMode mode : {GlobalFrontierMode::Off, GlobalFrontierMode::Fallback}) {
    PlannerConfig cfg;
    cfg.global_frontiers.mode = mode;
    Planner planner(runtime, cfg);
    planner.plan(far.view(), bounds, State::hover(Eigen::Vector3d(0.0, 12.0, 0.0), M_PI / 2));
    const PlanResult r = planner.plan(here.view(), bounds, start);
    EXPECT_EQ(r.frontier_cells, 0u);
    ASSERT_GE(r.chosen, 0);
    const auto& chosen = r.scores[static_cast<std::size_t>(r.chosen)];
    const Eigen::Vector3d end = r.trajectory.derivative(0, r.trajectory.duration_s()).head<3>();
    if (mode == GlobalFrontierMode::Off) {
      EXPECT_FALSE(r.global_frontier);
      EXPECT_EQ(r.global_frontier_cells, 0u);
      for (const auto& s : r.scores) EXPECT_EQ(s.frontier_reward_m, 0.0);
    } else {
      EXPECT_TRUE(r.global_frontier);
      EXPECT_GT(r.global_frontier_cells, 0u);
      EXPECT_TRUE(std::isfinite(r.start_frontier_distance_m));
      EXPECT_NEAR(r.start_frontier_distance_m, 18.0, 1.5);  // up the branch to its open end
      EXPECT_GT(chosen.frontier_reward_m, 0.3);
      EXPECT_GT(end.y(), 0.3) << "turns into the branch";
    }
  }
}

}  // namespace
}  // namespace gmmx::planner
