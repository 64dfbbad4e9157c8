// The sparse EntropyGrid against a dense LocalGrid traced with the same rays over the same box
// (simulated LiDAR scans in box-room and the procedural cave): the same log-odds in every cell, the
// same known cells, and the same fixed-point entropy sum; bounds of 5e9 cells (a 1 km mine's) cost
// only the observed blocks; region coverage against a brute-force count; the memory cap; bad input.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "pipeline/map/entropy_grid.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/scan_rays.h"
#include "pipeline/sim/lidar.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/world.h"
#include "runtime/runtime.h"

namespace gmmx {
namespace {

rt::Runtime cpu_runtime() {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  return rt::Runtime(o);
}

/// A few LiDAR scans around the world's start poses (positions and yaws varied).
std::vector<Frame> scans(const sim::World& w, int count) {
  const sim::RayCaster caster(w.mesh);
  const sim::Lidar lidar;
  std::vector<Frame> out;
  for (int i = 0; i < count; ++i) {
    const sim::StartPose& s = w.starts[static_cast<std::size_t>(i) % w.starts.size()];
    Pose T = Pose::Identity();
    T.translate(s.position_m + Eigen::Vector3d(0.37 * i, -0.21 * i, 0.05 * (i % 3)));
    T.rotate(Eigen::AngleAxisd(s.yaw_rad + 0.9 * i, Eigen::Vector3d::UnitZ()));
    out.push_back(lidar.scan(caster, T, 0.1 * i, static_cast<std::uint64_t>(i)));
  }
  return out;
}

Box grown(const Box& b, float m) {
  Box g = b;
  g.min.array() -= m;
  g.max.array() += m;
  return g;
}

/// The documented fixed-point sum (2^-32 nats per unit, known cells as their difference from ln 2)
/// over a dense grid, plus cells x ln 2.
double dense_entropy(const LocalGrid& g) {
  const auto units = [](double nats) { return static_cast<std::int64_t>(std::llround(nats * 4294967296.0)); };
  std::int64_t sum = 0;
  for (std::size_t i = 0; i < g.spec().cell_count(); ++i) {
    if (g.observed()[i]) sum += units(EntropyGrid::cell_entropy_nats(g.log_odds()[i])) - units(std::log(2.0));
  }
  return static_cast<double>(g.spec().cell_count()) * std::log(2.0) + static_cast<double>(sum) / 4294967296.0;
}

struct Comparison {
  std::size_t mismatched = 0;  ///< cells whose known flag or log-odds differ
  std::size_t known = 0;       ///< known cells of the dense grid
};

/// Inserts the scans into both grids (each scan one batch), checking after each.
Comparison compare_with_dense(const sim::World& w, const Box& bounds, int count) {
  rt::Runtime runtime = cpu_runtime();
  EntropyGridConfig cfg;
  cfg.bounds = bounds;
  EntropyGrid eg(cfg);
  LocalGridConfig lc;
  lc.resolution_m = cfg.resolution_m;
  LocalGrid dense = LocalGrid::covering(bounds, lc);
  EXPECT_EQ(dense.spec().dims, eg.spec().dims);
  EXPECT_EQ(dense.origin_key(), eg.origin_key());
  const rt::LogOddsParams p = cfg.sensor.log_odds_params(), q = dense.log_odds_params();
  EXPECT_TRUE(p.hit == q.hit && p.miss == q.miss && p.clamp_min == q.clamp_min && p.clamp_max == q.clamp_max);
  Comparison c;
  for (const Frame& f : scans(w, count)) {
    const ScanRays rays = scan_rays(f, cfg.sensor.r_max());
    eg.insert_rays(runtime, rays.batch());
    dense.insert(runtime, rays.batch(), {}, cfg.sensor.r_max());
    EXPECT_EQ(eg.entropy_nats(), eg.recompute_entropy_nats());
  }
  const GridSpec& s = dense.spec();
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x) {
        const std::size_t i = s.linear(x, y, z);
        const auto l = eg.log_odds(dense.origin_key() + Eigen::Vector3i(x, y, z));
        const bool known = dense.observed()[i] != 0;
        c.known += known ? 1 : 0;
        if (l.has_value() != known || (known && *l != dense.log_odds()[i])) ++c.mismatched;
      }
  EXPECT_EQ(eg.known_cells(), c.known);
  if (c.mismatched == 0) {
    EXPECT_EQ(eg.entropy_nats(), dense_entropy(dense));
  }
  EXPECT_NEAR(eg.entropy_nats(), dense_entropy(dense), 1e-9 * eg.max_entropy_nats());
  EXPECT_LT(eg.entropy_nats(), eg.max_entropy_nats());
  return c;
}

TEST(EntropyGridSparse, EqualsADenseGridCellForCellInBoxRoom) {
  const sim::World w = sim::load_world("box-room");
  // Bounds larger than the room: every ray stays inside them and clear of their lower faces, the
  // case where the window's whole-cell shift reproduces the dense grid's arithmetic exactly.
  const Comparison c = compare_with_dense(w, grown(w.bounds, 4.0f), 6);
  EXPECT_GT(c.known, 20000u);
  EXPECT_EQ(c.mismatched, 0u);
  // The world's own bounds (the explorer's): the walls are the bounds' faces.
  const Comparison d = compare_with_dense(w, w.bounds, 6);
  EXPECT_GT(d.known, 20000u);
  EXPECT_EQ(d.mismatched, 0u);
}

TEST(EntropyGridSparse, EqualsADenseGridCellForCellInTheCave) {
  const sim::World w = sim::load_world("cave");
  const Comparison c = compare_with_dense(w, grown(w.bounds, 4.0f), 5);
  EXPECT_GT(c.known, 40000u);
  EXPECT_EQ(c.mismatched, 0u);
  const Comparison d = compare_with_dense(w, w.bounds, 5);
  EXPECT_EQ(d.mismatched, 0u);
}

TEST(EntropyGridSparse, ATraversalOfTheMovingLocalGridEqualsTracingTheScan) {
  // The explorer's shortcut: the onboard local grid (20 x 20 x 12 m, recentred on each scan) traces
  // a scan, the metrics grid applies that traversal (apply_traversal) instead of tracing it again.
  // Against a metrics grid that traces the same scans itself: the same cells, log-odds and entropy
  // but for rays grazing a cell face (the two grids' frames round differently).
  rt::Runtime runtime = cpu_runtime();
  for (const char* name : {"box-room", "cave"}) {
    const sim::World w = sim::load_world(name);
    EntropyGridConfig cfg;
    cfg.bounds = w.bounds;
    EntropyGrid shared(cfg), traced(cfg);
    LocalGrid local(LocalGridConfig{}, cfg.sensor);
    std::size_t applied = 0;
    for (const Frame& f : scans(w, 8)) {
      local.recenter(f.T_W_S);
      const ScanRays rays = scan_rays(f, cfg.sensor.r_max());
      local.insert(runtime, rays.batch());
      const ScanTraversal tr = local.last_traversal();
      EXPECT_EQ(tr.key0, local.origin_key());
      ASSERT_TRUE(shared.apply_traversal(tr));
      ++applied;
      traced.insert_rays(runtime, rays.batch());
      EXPECT_EQ(shared.entropy_nats(), shared.recompute_entropy_nats());
    }
    EXPECT_EQ(applied, 8u);
    std::size_t mismatched = 0, known = 0;
    traced.cells().for_each_block([&](const Eigen::Vector3i& bkey, const EntropyGrid::Cells::Block&) {
      for (int i = 0; i < EntropyGrid::Cells::kBlockCells; ++i) {
        const Eigen::Vector3i key = EntropyGrid::Cells::cell_key(bkey, i);
        const auto a = traced.log_odds(key), b = shared.log_odds(key);
        known += a.has_value() ? 1 : 0;
        if (a.has_value() != b.has_value() || (a && *a != *b)) ++mismatched;
      }
    });
    shared.cells().for_each_block([&](const Eigen::Vector3i& bkey, const EntropyGrid::Cells::Block&) {
      for (int i = 0; i < EntropyGrid::Cells::kBlockCells; ++i) {
        const Eigen::Vector3i key = EntropyGrid::Cells::cell_key(bkey, i);
        if (shared.log_odds(key) && !traced.log_odds(key)) ++mismatched;
      }
    });
    EXPECT_GT(known, 20000u) << name;
    EXPECT_EQ(mismatched, 0u) << name << ": " << mismatched << " of " << known;
    EXPECT_NEAR(shared.entropy_nats(), traced.entropy_nats(), 1e-3 * (traced.max_entropy_nats() - traced.entropy_nats()))
        << name;
  }
  // Malformed traversals change nothing.
  EntropyGridConfig cfg;
  cfg.bounds = sim::load_world("box-room").bounds;
  EntropyGrid g(cfg);
  const std::vector<std::uint32_t> words(4, 0x55555555u);
  EXPECT_FALSE(g.apply_traversal({Eigen::Vector3i::Zero(), {4, 4, 4}, 0.4f, words.data(), words.size()}));  // resolution
  EXPECT_FALSE(g.apply_traversal({Eigen::Vector3i::Zero(), {4, 4, 5}, 0.2f, words.data(), words.size()}));  // word count
  EXPECT_FALSE(g.apply_traversal({Eigen::Vector3i::Zero(), {4, 4, 4}, 0.2f, nullptr, 4}));
  EXPECT_EQ(g.known_cells(), 0u);
  // Marks outside the bounds are dropped.
  const Eigen::Vector3i outside = g.origin_key() - Eigen::Vector3i(10, 10, 10);
  EXPECT_TRUE(g.apply_traversal({outside, {4, 4, 4}, 0.2f, words.data(), words.size()}));
  EXPECT_EQ(g.known_cells(), 0u);
  EXPECT_TRUE(g.apply_traversal({g.origin_key(), {4, 4, 4}, 0.2f, words.data(), words.size()}));
  EXPECT_EQ(g.known_cells(), 64u);
}

TEST(EntropyGridSparse, MineSizedBoundsCostOnlyTheObservedBlocks) {
  // 1 km x 1 km x 40 m at 0.2 m: 5e9 cells, beyond 2^32; unknown space is counted analytically.
  rt::Runtime runtime = cpu_runtime();
  const sim::World w = sim::load_world("box-room");
  EntropyGridConfig cfg;
  cfg.bounds.min = Eigen::Vector3f(-500.0f, -500.0f, -20.0f);
  cfg.bounds.max = Eigen::Vector3f(500.0f, 500.0f, 20.0f);
  EntropyGrid eg(cfg);
  EXPECT_EQ(eg.cell_count(), std::uint64_t{5000} * 5000 * 200);
  EXPECT_DOUBLE_EQ(eg.max_entropy_nats(), 5.0e9 * std::log(2.0));
  EXPECT_EQ(eg.entropy_nats(), eg.max_entropy_nats());
  EXPECT_EQ(eg.memory_bytes(), 0u);
  EntropyGridConfig small = cfg;
  small.bounds = grown(w.bounds, 4.0f);
  EntropyGrid ref(small);
  for (const Frame& f : scans(w, 4)) {
    eg.insert_scan(runtime, f);
    ref.insert_scan(runtime, f);
  }
  EXPECT_EQ(eg.entropy_nats(), eg.recompute_entropy_nats());
  // The same cells as over small bounds, but for the float rounding of a farther frame origin
  // (rays through a cell face, edge or corner within float rounding of it).
  const rt::CellBox box{ref.origin_key(), ref.origin_key() + ref.spec().dims};
  const DenseCells a = eg.dense(box), b = ref.dense(box);
  ASSERT_EQ(a.observed.size(), b.observed.size());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < a.observed.size(); ++i) {
    differ += (a.observed[i] != b.observed[i] || (a.observed[i] && a.log_odds[i] != b.log_odds[i])) ? 1 : 0;
  }
  RecordProperty("cells_differing_from_small_bounds", static_cast<int>(differ));
  EXPECT_LE(static_cast<double>(differ), 1e-3 * static_cast<double>(ref.known_cells()));
  EXPECT_EQ(eg.known_cells(), static_cast<std::size_t>(std::count(a.observed.begin(), a.observed.end(), 1)));
  EXPECT_NEAR(eg.max_entropy_nats() - eg.entropy_nats(), ref.max_entropy_nats() - ref.entropy_nats(),
              1e-3 * (ref.max_entropy_nats() - ref.entropy_nats()));
  // Memory: the blocks the scans touched (a few MB), nothing for the rest of the box.
  EXPECT_LT(eg.memory_bytes(), std::size_t{8} << 20);
  EXPECT_LT(eg.memory_bytes(), 4 * ref.memory_bytes());
}

TEST(EntropyGridSparse, RegionCoverageCountsKnownCellsInsideTheRegion) {
  rt::Runtime runtime = cpu_runtime();
  const sim::World w = sim::load_world("box-room");
  EntropyGridConfig cfg;
  cfg.bounds = w.bounds;
  EntropyGrid before(cfg), after(cfg);
  // A region: every other cell of the room's west half, and some cells outside the bounds.
  auto region = std::make_shared<CellSet>();
  for (int z = -3; z < 15; ++z)
    for (int y = 0; y < 40; ++y)
      for (int x = 0; x < 30; ++x)
        if ((x + y + z) % 2 == 0) region->insert(Eigen::Vector3i(x, y, z));
  before.set_region(region);
  EXPECT_EQ(before.region_cells(), region->count());
  EXPECT_EQ(before.region_known_cells(), 0u);
  const std::vector<Frame> frames = scans(w, 4);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    before.insert_scan(runtime, frames[i]);
    after.insert_scan(runtime, frames[i]);
    std::size_t brute = 0;
    region->for_each([&](const Eigen::Vector3i& k) { brute += before.log_odds(k).has_value() ? 1 : 0; });
    EXPECT_EQ(before.region_known_cells(), brute) << "scan " << i;
    EXPECT_GT(brute, 0u);
    EXPECT_DOUBLE_EQ(before.region_known_fraction(), static_cast<double>(brute) / static_cast<double>(region->count()));
  }
  after.set_region(region);  // given after the scans: counted from the stored cells
  EXPECT_EQ(after.region_known_cells(), before.region_known_cells());
  after.set_region(nullptr);
  EXPECT_EQ(after.region_cells(), 0u);
  EXPECT_EQ(after.region_known_fraction(), 0.0);
}

TEST(EntropyGridSparse, DenseSubBoxAndLookupsOutsideTheBounds) {
  rt::Runtime runtime = cpu_runtime();
  const sim::World w = sim::load_world("box-room");
  EntropyGridConfig cfg;
  cfg.bounds = w.bounds;
  EntropyGrid eg(cfg);
  eg.insert_scan(runtime, scans(w, 1)[0]);
  const rt::CellBox keys{Eigen::Vector3i(-5, 3, 2), Eigen::Vector3i(20, 17, 9)};  // sticks out at -x
  const DenseCells d = eg.dense(keys);
  EXPECT_EQ(d.spec.dims, Eigen::Vector3i(20, 14, 7));
  std::size_t known = 0;
  for (int z = 0; z < d.spec.dims.z(); ++z)
    for (int y = 0; y < d.spec.dims.y(); ++y)
      for (int x = 0; x < d.spec.dims.x(); ++x) {
        const auto l = eg.log_odds(Eigen::Vector3i(x, 3 + y, 2 + z));
        const std::size_t i = d.spec.linear(x, y, z);
        ASSERT_EQ(l.has_value(), d.observed[i] != 0);
        if (l) {
          EXPECT_EQ(*l, d.log_odds[i]);
        }
        known += l ? 1 : 0;
      }
  EXPECT_GT(known, 0u);
  EXPECT_FALSE(eg.log_odds(Eigen::Vector3i(-1, 5, 5)).has_value());
  EXPECT_EQ(eg.dense(rt::CellBox{Eigen::Vector3i(-9, 0, 0), Eigen::Vector3i(-1, 5, 5)}).log_odds.size(), 0u);
}

TEST(EntropyGridSparse, MemoryCapAndBadConfig) {
  rt::Runtime runtime = cpu_runtime();
  const sim::World w = sim::load_world("box-room");
  EntropyGridConfig cfg;
  cfg.bounds = w.bounds;
  cfg.memory_limit_bytes = 64 * 1024;
  EntropyGrid eg(cfg);
  try {
    eg.insert_scan(runtime, scans(w, 1)[0]);
    ADD_FAILURE() << "no std::length_error";
  } catch (const std::length_error& e) {
    EXPECT_NE(std::string(e.what()).find("map larger than the memory limit"), std::string::npos) << e.what();
  }
  EXPECT_LE(eg.memory_bytes(), cfg.memory_limit_bytes);
  EXPECT_THROW(EntropyGrid(EntropyGridConfig{}), std::invalid_argument);  // empty bounds
  EntropyGridConfig bad;
  bad.bounds = w.bounds;
  bad.resolution_m = 0.0f;
  EXPECT_THROW(EntropyGrid{bad}, std::invalid_argument);
  bad = {};
  bad.bounds = w.bounds;
  bad.bounds.max.x() = std::nanf("");
  EXPECT_THROW(EntropyGrid{bad}, std::invalid_argument);
  bad = {};
  bad.bounds = w.bounds;
  bad.sensor.p_hit = 0.3;
  EXPECT_THROW(EntropyGrid{bad}, std::invalid_argument);
  bad = {};
  bad.bounds = w.bounds;
  bad.sensor.r_max_m = -1.0;
  EXPECT_THROW(EntropyGrid{bad}, std::invalid_argument);
}

}  // namespace
}  // namespace gmmx
