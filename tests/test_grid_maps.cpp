// LocalGrid recentring (novel boxes of Fig. 4 checked cell by cell, overlap copy), the OG baseline's
// changesets against a brute-force diff of the global map, the entropy grid's incremental sum
// against a from-scratch recomputation and the closed-form entropy, and ROC AUC against a brute-force
// pair count and scikit-learn.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "pipeline/map/entropy_grid.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/og_map.h"
#include "pipeline/map/roc.h"
#include "pipeline/map/scan_rays.h"
#include "runtime/runtime.h"
#include "support/philox_words.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

test::PhiloxWords rng_of(std::uint32_t seed) { return test::PhiloxWords(seed, 0x85EBCA6Bu); }

using Key = std::tuple<int, int, int>;
Key key_t(const Eigen::Vector3i& k) { return {k.x(), k.y(), k.z()}; }

rt::Runtime cpu_runtime() {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  return rt::Runtime(o);
}

TEST(LocalGrid, DefaultsFollowThePaperAndOctomap) {
  LocalGrid g;
  EXPECT_EQ(g.spec().dims, Eigen::Vector3i(100, 100, 60));  // 20 x 20 x 12 m at 0.2 m (Sec. VI)
  EXPECT_FLOAT_EQ(g.log_odds_params().hit, std::log(0.7f / 0.3f));
  EXPECT_FLOAT_EQ(g.log_odds_params().clamp_max, std::log(0.971f / 0.029f));
  // The centre cell holds the centre; the origin is on the lattice.
  LocalGrid h(LocalGridConfig{}, SensorModel{}, Eigen::Vector3d(3.05, -7.3, 1.01));
  const Eigen::Vector3i c = h.spec().cell_of(Eigen::Vector3f(3.05f, -7.3f, 1.01f));
  EXPECT_EQ(c, h.center_cell());
  const Eigen::Vector3f k = h.spec().origin_m / 0.2f;
  EXPECT_LT((k - k.array().round().matrix()).cwiseAbs().maxCoeff(), 1e-4f);
  for (std::size_t i = 0; i < h.spec().cell_count(); i += 997) EXPECT_EQ(h.view().classify(i), CellClass::Unknown);
}

TEST(LocalGrid, RejectsBadConfigAndPositions) {
  LocalGridConfig c;
  c.resolution_m = 0.0f;
  EXPECT_THROW(LocalGrid{c}, std::invalid_argument);
  c = {};
  c.size_m.y() = -1.0f;
  EXPECT_THROW(LocalGrid{c}, std::invalid_argument);
  c = {};
  SensorModel bad;
  bad.p_hit = 0.4;
  EXPECT_THROW(LocalGrid(c, bad), std::invalid_argument);
  c = {};
  c.size_m = Eigen::Vector3f(1e4f, 1e4f, 1e4f);
  EXPECT_THROW(LocalGrid{c}, std::invalid_argument);
  LocalGrid g;
  EXPECT_THROW(g.recenter(Eigen::Vector3d(std::nan(""), 0, 0)), std::invalid_argument);
  EXPECT_THROW(g.recenter(Eigen::Vector3d(1e12, 0, 0)), std::invalid_argument);
  Box empty;
  EXPECT_THROW(LocalGrid::covering(empty), std::invalid_argument);
}

TEST(LocalGrid, NovelBoxesExactlyCoverTheNewRegionAndOverlapIsCopied) {
  LocalGridConfig cfg;
  cfg.size_m = Eigen::Vector3f(4.0f, 3.0f, 2.4f);  // 20 x 15 x 12 cells
  cfg.resolution_m = 0.2f;
  auto rng = rng_of(21);
  LocalGrid g(cfg, SensorModel{}, Eigen::Vector3d(0.3, -0.2, 0.1));
  // Known random content, so the copy is checked value by value.
  auto fill = [&] {
    auto lo = g.log_odds();
    auto ob = g.observed();
    for (std::size_t i = 0; i < lo.size(); ++i) {
      ob[i] = rng.uniform(0, 1) < 0.7f ? 1 : 0;
      lo[i] = ob[i] ? rng.uniform(-2, 3.5f) : 0.0f;
    }
  };
  fill();
  Eigen::Vector3d pos(0.3, -0.2, 0.1);
  int big_moves = 0, no_moves = 0;
  for (int step = 0; step < 300; ++step) {
    // Moves of every size: sub-cell (often no move), a few cells, and larger than the grid.
    const float scale = step % 10 == 0 ? 8.0f : (step % 3 == 0 ? 0.15f : 1.2f);
    const Eigen::Vector3d delta(rng.uniform(-scale, scale), rng.uniform(-scale, scale), rng.uniform(-scale, scale));
    // Keep a copy of the old grid by key.
    std::map<Key, std::pair<std::uint8_t, float>> old;
    const Eigen::Vector3i old_key = g.origin_key();
    const Eigen::Vector3i d = g.spec().dims;
    for (int z = 0; z < d.z(); ++z)
      for (int y = 0; y < d.y(); ++y)
        for (int x = 0; x < d.x(); ++x) {
          const std::size_t i = g.spec().linear(x, y, z);
          old[key_t(old_key + Eigen::Vector3i(x, y, z))] = {g.observed()[i], g.log_odds()[i]};
        }
    pos += delta;
    const auto boxes = g.recenter(pos);
    const Eigen::Vector3i new_key = g.origin_key();
    EXPECT_EQ(g.spec().cell_of(pos.cast<float>()), g.center_cell());
    ASSERT_LE(boxes.size(), 3u);
    if (new_key == old_key) {
      EXPECT_TRUE(boxes.empty());
      ++no_moves;
    }
    if (((new_key - old_key).cwiseAbs().array() >= d.array()).any()) {
      ++big_moves;
      ASSERT_EQ(boxes.size(), 1u);
      EXPECT_EQ(boxes[0].cells, (CellBox{Eigen::Vector3i::Zero(), d}));
    }
    // Cell by cell: each cell of b_{t+1} is in exactly one box iff it is outside b_t.
    std::vector<int> cover(g.spec().cell_count(), 0);
    for (const auto& b : boxes) {
      EXPECT_FALSE(b.cells.empty());
      EXPECT_EQ(b.keys.lo, b.cells.lo + new_key);
      EXPECT_EQ(b.keys.hi, b.cells.hi + new_key);
      EXPECT_LT((b.world.min - (g.spec().origin_m + 0.2f * b.cells.lo.cast<float>())).norm(), 1e-4f);
      EXPECT_LT((b.world.max - (g.spec().origin_m + 0.2f * b.cells.hi.cast<float>())).norm(), 1e-4f);
      for (int z = b.cells.lo.z(); z < b.cells.hi.z(); ++z)
        for (int y = b.cells.lo.y(); y < b.cells.hi.y(); ++y)
          for (int x = b.cells.lo.x(); x < b.cells.hi.x(); ++x) {
            ASSERT_TRUE(g.spec().in_bounds(x, y, z));
            ++cover[g.spec().linear(x, y, z)];
          }
    }
    for (int z = 0; z < d.z(); ++z)
      for (int y = 0; y < d.y(); ++y)
        for (int x = 0; x < d.x(); ++x) {
          const std::size_t i = g.spec().linear(x, y, z);
          const auto it = old.find(key_t(new_key + Eigen::Vector3i(x, y, z)));
          const bool in_old = it != old.end();
          ASSERT_EQ(cover[i], in_old ? 0 : 1) << "step " << step << " cell " << x << "," << y << "," << z;
          if (in_old) {  // the overlap is the old grid, value for value
            ASSERT_EQ(g.observed()[i], it->second.first);
            ASSERT_EQ(g.log_odds()[i], it->second.second);
          } else {  // novel cells are unknown
            ASSERT_EQ(g.observed()[i], 0);
          }
        }
    if (step % 7 == 0) fill();
  }
  EXPECT_GT(big_moves, 10);
  EXPECT_GT(no_moves, 3);
}

TEST(LocalGrid, BoxDifferenceOfUnequalBoxes) {
  // b_new \ b_old for boxes of different sizes, brute force over the cells.
  auto rng = rng_of(4);
  for (int t = 0; t < 200; ++t) {
    CellBox a, b;
    for (int k = 0; k < 3; ++k) {
      a.lo[k] = static_cast<int>(rng.uniform(-5, 5));
      a.hi[k] = a.lo[k] + static_cast<int>(rng.uniform(1, 8));
      b.lo[k] = static_cast<int>(rng.uniform(-5, 5));
      b.hi[k] = b.lo[k] + static_cast<int>(rng.uniform(1, 8));
    }
    const auto parts = box_difference(a, b);
    ASSERT_LE(parts.size(), 6u);  // two slabs per axis at most when b lies inside a
    for (int z = a.lo.z(); z < a.hi.z(); ++z)
      for (int y = a.lo.y(); y < a.hi.y(); ++y)
        for (int x = a.lo.x(); x < a.hi.x(); ++x) {
          int n = 0;
          for (const auto& p : parts) n += p.contains({x, y, z});
          ASSERT_EQ(n, b.contains({x, y, z}) ? 0 : 1);
        }
    for (const auto& p : parts) {
      EXPECT_TRUE((p.lo.array() >= a.lo.array()).all() && (p.hi.array() <= a.hi.array()).all());
    }
  }
}

/// A synthetic raw scan inside a box room, sensor at origin with a random yaw.
Frame room_scan(test::PhiloxWords& rng, const Eigen::Vector3d& origin, int beams = 3000) {
  Frame f;
  f.T_W_S = Pose::Identity();
  f.T_W_S.translation() = origin;
  f.T_W_S.linear() = Eigen::AngleAxisd(static_cast<double>(rng.uniform(0, 6.28f)), Eigen::Vector3d::UnitZ()).toRotationMatrix();
  f.points.resize(3, beams);
  int nr = 0;
  Points no_ret(3, beams);
  int np = 0;
  for (int i = 0; i < beams; ++i) {
    const float az = rng.uniform(0, 6.2831853f), el = rng.uniform(-0.5f, 0.5f);
    const Eigen::Vector3f d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    if (i % 17 == 0) {  // beams with no return
      no_ret.col(nr++) = d;
      continue;
    }
    const float r = rng.uniform(0.5f, 7.0f);  // some beyond r_max: free to r_max
    f.points.col(np++) = d * r;
  }
  f.points.conservativeResize(3, np);
  f.no_return_dirs = no_ret.leftCols(nr);
  return f;
}

TEST(OgMap, ChangesetIsExactlyTheChangedVoxels) {
  rt::Runtime runtime = cpu_runtime();
  OgMap og;
  LocalGrid local;
  auto rng = rng_of(8);
  std::size_t total = 0;
  for (int scan = 0; scan < 8; ++scan) {
    std::map<Key, float> before;
    og.global().for_each_known([&](const Eigen::Vector3i& k, float l) { before[key_t(k)] = l; });
    const Frame f = room_scan(rng, Eigen::Vector3d(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-0.5f, 0.5f)));
    const Changeset c = og.insert_scan(runtime, f, &local);
    std::map<Key, float> after;
    og.global().for_each_known([&](const Eigen::Vector3i& k, float l) { after[key_t(k)] = l; });
    std::map<Key, float> expected;
    for (const auto& [k, l] : after) {
      const auto it = before.find(k);
      if (it == before.end() || it->second != l) expected[k] = l;
    }
    std::map<Key, float> got;
    for (const auto& v : c) {
      const Key k = key_t(og.global().key_of(v.center));
      EXPECT_TRUE(got.emplace(k, v.log_odds).second) << "voxel listed twice";
      // Centres are voxel centres.
      const Eigen::Vector3f back = og.global().center_of(og.global().key_of(v.center));
      EXPECT_LT((back - v.center).norm(), 1e-5f);
    }
    EXPECT_EQ(got, expected) << "scan " << scan;
    EXPECT_GT(c.size(), 100u);
    EXPECT_EQ(OgMap::payload_bytes(c), c.size() * 16);
    total += c.size();
  }
  // The local grid got the same rays: every known local cell is known globally with the same value
  // except where float rounding of the two grids' cell coordinates picks another voxel (rare).
  std::size_t local_known = 0, agree = 0;
  const GridView v = local.view();
  for (int z = 0; z < v.spec.dims.z(); ++z)
    for (int y = 0; y < v.spec.dims.y(); ++y)
      for (int x = 0; x < v.spec.dims.x(); ++x) {
        const std::size_t i = v.spec.linear(x, y, z);
        if (!v.known(i)) continue;
        ++local_known;
        const auto g = og.global().log_odds(local.origin_key() + Eigen::Vector3i(x, y, z));
        agree += g && *g == v.log_odds[i];
      }
  EXPECT_GT(local_known, 10000u);
  EXPECT_GT(static_cast<double>(agree), 0.999 * static_cast<double>(local_known));
  EXPECT_GT(total, 1000u);
}

TEST(OgMap, SparseGridAcrossBlockBoundariesAndNegativeKeys) {
  SparseLogOddsGrid g(0.2f);
  const Eigen::Vector3i k(-1, -16, 17);
  EXPECT_FALSE(g.log_odds(k).has_value());
  float v = 0;
  EXPECT_TRUE(g.update(k, true, &v));
  EXPECT_FLOAT_EQ(*g.log_odds(k), v);
  EXPECT_FALSE(g.log_odds(Eigen::Vector3i(-1, -16, 16)).has_value());
  for (int i = 0; i < 20; ++i) g.update(k, true);
  EXPECT_FALSE(g.update(k, true));  // clamped: no change, not in a changeset
  EXPECT_EQ(g.known_cells(), 1u);
  EXPECT_EQ(g.key_of(g.center_of(k)), k);
}

TEST(EntropyGrid, IncrementalEqualsRecomputedAndClosedForm) {
  rt::Runtime runtime = cpu_runtime();
  EntropyGridConfig cfg;
  cfg.bounds.min = Eigen::Vector3f(-6, -6, -2);
  cfg.bounds.max = Eigen::Vector3f(6, 6, 2);
  EntropyGrid eg(cfg);
  EXPECT_NEAR(eg.entropy_nats(), eg.max_entropy_nats(), 1e-6 * eg.max_entropy_nats());
  EXPECT_EQ(eg.known_cells(), 0u);
  auto rng = rng_of(12);
  double last = eg.entropy_nats();
  for (int scan = 0; scan < 10; ++scan) {
    // Origins near the bounds' edge too, so rays are clipped to the bounds.
    eg.insert_scan(runtime, room_scan(rng, Eigen::Vector3d(rng.uniform(-5, 5), rng.uniform(-5, 5), 0.0)));
    EXPECT_EQ(eg.entropy_nats(), eg.recompute_entropy_nats()) << "scan " << scan;  // fixed point: exact
    // Closed form in double over the cells, p_i = sigmoid(l_i), unknown p = 0.5.
    const DenseCells cells = eg.dense(CellBox{eg.origin_key(), eg.origin_key() + eg.spec().dims});
    const GridView v = cells.view();
    double h = 0.0;
    std::size_t known = 0;
    for (std::size_t i = 0; i < v.spec.cell_count(); ++i) {
      if (!v.known(i)) {
        h += std::log(2.0);
        continue;
      }
      ++known;
      const double p = 1.0 / (1.0 + std::exp(-static_cast<double>(v.log_odds[i])));
      h -= p * std::log(p) + (1.0 - p) * std::log(1.0 - p);
    }
    // Tolerance: fixed-point rounding of 2^-33 nats per cell plus double summation of ~1e5 terms.
    EXPECT_NEAR(eg.entropy_nats(), h, 1e-6 * h);
    EXPECT_EQ(eg.known_cells(), known);
    EXPECT_NEAR(eg.explored_volume_m3(), static_cast<double>(known) * 0.008, 1e-9 * static_cast<double>(known));
    EXPECT_LT(eg.entropy_nats(), last);  // new observations only reduce entropy here
    last = eg.entropy_nats();
  }
  EXPECT_THROW(EntropyGrid(EntropyGridConfig{}), std::invalid_argument);  // empty bounds
}

double brute_auc(const std::vector<float>& s, const std::vector<std::uint8_t>& y) {
  double num = 0.0, pairs = 0.0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (!y[i]) continue;
    for (std::size_t j = 0; j < s.size(); ++j) {
      if (y[j]) continue;
      pairs += 1.0;
      num += s[i] > s[j] ? 1.0 : (s[i] == s[j] ? 0.5 : 0.0);
    }
  }
  return num / pairs;
}

TEST(Roc, MannWhitneyEqualsBruteForceWithTies) {
  auto rng = rng_of(31);
  for (int t = 0; t < 20; ++t) {
    std::vector<float> s(500);
    std::vector<std::uint8_t> y(500);
    for (std::size_t i = 0; i < s.size(); ++i) {
      y[i] = rng.uniform(0, 1) < 0.3f;
      // Coarse scores (many ties), shifted for positives.
      s[i] = std::round((rng.uniform(0, 1) + (y[i] ? 0.3f : 0.0f)) * 8.0f) / 8.0f;
    }
    y[0] = 1;
    y[1] = 0;
    EXPECT_NEAR(roc_auc(s, y), brute_auc(s, y), 1e-12);
  }
  const std::vector<float> s = {0.1f, 0.2f};
  EXPECT_THROW(roc_auc(s, std::vector<std::uint8_t>{1, 1}), std::invalid_argument);
  EXPECT_THROW(roc_auc(s, std::vector<std::uint8_t>{1}), std::invalid_argument);
  EXPECT_THROW(roc_auc(std::vector<float>{0.1f, std::nanf("")}, std::vector<std::uint8_t>{1, 0}), std::invalid_argument);
  EXPECT_DOUBLE_EQ(roc_auc(std::vector<float>{0.5f, 0.5f}, std::vector<std::uint8_t>{1, 0}), 0.5);
}

TEST(Roc, AgreesWithScikitLearn) {
  auto rng = rng_of(77);
  std::vector<float> s(3000);
  std::vector<std::uint8_t> y(3000);
  for (std::size_t i = 0; i < s.size(); ++i) {
    y[i] = rng.uniform(0, 1) < 0.2f;
    s[i] = std::round((rng.uniform(0, 1) * 0.7f + (y[i] ? 0.25f : 0.0f)) * 50.0f) / 50.0f;
  }
  const std::string dir = test::temp_dir("roc");
  const std::string path = dir + "/scores.txt";
  {
    std::ofstream out(path);
    out.precision(9);
    for (std::size_t i = 0; i < s.size(); ++i) out << s[i] << ' ' << int(y[i]) << '\n';
  }
  std::string stdout_text;
  const std::string cmd = std::string(GMMX_PYTHON) +
                          " -c \"import numpy as np, sklearn.metrics as m; d = np.loadtxt('" + path +
                          "'); print(repr(m.roc_auc_score(d[:, 1], d[:, 0])))\"";
  const int rc = test::run_command(cmd, &stdout_text);
  if (rc != 0) GTEST_SKIP() << "scikit-learn not available via " << GMMX_PYTHON;
  const double sk = std::stod(stdout_text);
  // The scores round-trip through decimal text with 9 digits: exact for these multiples of 1/50.
  EXPECT_NEAR(roc_auc(s, y), sk, 1e-12);
}

TEST(Roc, ReferenceGridAndOccupancyAuc) {
  rt::Runtime runtime = cpu_runtime();
  auto rng = rng_of(5);
  std::vector<Frame> frames;
  for (int i = 0; i < 3; ++i) frames.push_back(room_scan(rng, Eigen::Vector3d(0.1 * i, 0.0, 0.0)));
  for (float res : {0.1f, 0.2f, 0.4f}) {
    ReferenceGridConfig cfg;
    cfg.box.min = Eigen::Vector3f(-3, -3, -1);
    cfg.box.max = Eigen::Vector3f(3, 3, 1);
    cfg.resolution_m = res;
    const LocalGrid ref = reference_grid(runtime, frames, cfg);
    // Snapped outwards to the lattice: floor(min / res) .. ceil(max / res).
    for (int a = 0; a < 3; ++a) {
      const double r = static_cast<double>(res);
      const int lo = static_cast<int>(std::floor(static_cast<double>(cfg.box.min[a]) / r));
      const int hi = static_cast<int>(std::ceil(static_cast<double>(cfg.box.max[a]) / r));
      EXPECT_EQ(ref.spec().dims[a], hi - lo) << "axis " << a << " res " << res;
    }
    // The reference against itself scores 1; against the prior everywhere, 0.5.
    const OccupancyAuc self = occupancy_auc(ref.view(), ref.view());
    EXPECT_GT(self.positives, 10u);
    EXPECT_GT(self.negatives, 100u);
    EXPECT_DOUBLE_EQ(self.auc, 1.0);
    std::vector<float> flat(ref.spec().cell_count(), 0.5f);
    EXPECT_DOUBLE_EQ(occupancy_auc(ref.view(), flat).auc, 0.5);
    LocalGrid other = LocalGrid::covering(Box{Eigen::Vector3f(-3, -3, -1), Eigen::Vector3f(3, 3, 1.4f)});
    EXPECT_THROW(occupancy_auc(ref.view(), other.view()), std::invalid_argument);
  }
}

}  // namespace
}  // namespace gmmx
