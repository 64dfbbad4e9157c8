// GmmMap: the keyframe policy, and submap extraction (KD-tree radius query + ray-box kernel) against a
// brute-force scan of every component of every keyframe with the double-precision segment-box
// reference, on random maps and every backend, as keyframes arrive.
#include <cstring>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "pipeline/map/gmm_map.h"
#include "reference/ray_box_reference.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

/// A disagreement with the brute force is accepted only for a segment that grazes a box: moving
/// the box faces by this much (m) flips the reference's answer (float slab arithmetic).
constexpr double kGrazeMarginM = 1e-4;

GaussianComponent component_at(const Eigen::Vector3f& mean) {
  GaussianComponent c{};
  c.cov[0] = c.cov[3] = c.cov[5] = 0.01f;
  c.set_mean(mean);
  c.weight = 0.01f;
  return c;
}

Keyframe random_keyframe(std::mt19937& rng, std::uint64_t id, float extent, double r_max) {
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Keyframe k;
  k.id = id;
  k.t = double(id);
  k.T_W_S.translation() = Eigen::Vector3f(extent * u(rng), extent * u(rng), 2.0f * u(rng)).cast<double>();
  const Eigen::Vector3f o = k.T_W_S.translation().cast<float>();
  for (int f = 0; f < 2; ++f) {
    Gmm& g = f ? k.free : k.occupied;
    g.support = 1000;
    for (int m = 0; m < 100; ++m) {
      Eigen::Vector3f d(u(rng), u(rng), 0.3f * u(rng));
      d.normalize();
      // Occupied means anywhere within r_max; free means (projected returns) at 0.5 - 1 r_max.
      const float r = float(r_max) * (f ? 0.5f + 0.5f * std::abs(u(rng)) : std::abs(u(rng)));
      g.components.push_back(component_at(o + r * d));
    }
  }
  return k;
}

/// Brute force: (keyframe, free, index) of every component whose origin -> mean segment meets a box
/// grown by the margin; plus the set of grazing ones, whose answer may go either way.
void brute_force(const GmmMap& map, std::span<const Box> boxes, std::set<std::tuple<std::size_t, int, std::uint32_t>>& hit,
                 std::set<std::tuple<std::size_t, int, std::uint32_t>>& graze) {
  const double margin = map.config().box_margin_m;
  for (std::size_t k = 0; k < map.size(); ++k) {
    const Keyframe& kf = map.keyframes()[k];
    const Eigen::Vector3d o = kf.T_W_S.translation().cast<float>().cast<double>();  // the kernel's float origin
    for (int f = 0; f < 2; ++f) {
      const Gmm& g = f ? kf.free : kf.occupied;
      for (std::uint32_t m = 0; m < g.size(); ++m) {
        const Eigen::Vector3d e = g.components[m].mean_vec().cast<double>();
        bool any = false, near = false;
        for (const Box& b : boxes) {
          if (b.empty()) continue;
          const Eigen::Vector3d lo = b.min.cast<double>().array() - margin, hi = b.max.cast<double>().array() + margin;
          const Eigen::Vector3d eps = Eigen::Vector3d::Constant(kGrazeMarginM);
          any |= reference::segment_meets_box(o, e, lo, hi);
          near |= reference::segment_meets_box(o, e, lo - eps, hi + eps) != reference::segment_meets_box(o, e, lo + eps, hi - eps);
        }
        if (any) hit.insert({k, f, m});
        if (near) graze.insert({k, f, m});
      }
    }
  }
}

class GmmMapSubmap : public ::testing::TestWithParam<test::BackendCase> {};

void check_against_brute_force(const test::BackendCase& backend, SubmapCandidates method) {
  rt::Runtime runtime(backend.options);
  std::mt19937 rng(2024);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  GmmMapConfig cfg;
  cfg.candidates = method;
  GmmMap map(cfg);
  std::size_t total_hits = 0;
  for (std::uint64_t id = 0; id < 60; ++id) {
    map.add(random_keyframe(rng, id, 25.0f, SensorModel{}.r_max_m));
    if (id % 6 != 5) continue;
    for (int q = 0; q < 4; ++q) {
      // 1-3 boxes like a recenter's novel slabs: thin in one axis, grid-sized in the others.
      std::vector<Box> boxes;
      const int nb = 1 + q % 3;
      const Eigen::Vector3f c(20.0f * u(rng), 20.0f * u(rng), 0.0f);
      for (int b = 0; b < nb; ++b) {
        Eigen::Vector3f half(10.0f, 10.0f, 6.0f);
        half[b] = 0.1f + 0.5f * std::abs(u(rng));
        Box box;
        box.min = c + Eigen::Vector3f(3.0f * u(rng), 3.0f * u(rng), 0.0f) - half;
        box.max = box.min + 2.0f * half;
        boxes.push_back(box);
      }
      boxes.push_back(Box{});  // an empty box is ignored
      const Submap sm = map.submap(runtime, boxes);
      std::set<std::tuple<std::size_t, int, std::uint32_t>> got, want, graze;
      std::size_t last = 0;
      for (const auto& k : sm.keyframes) {
        EXPECT_TRUE(got.empty() || k.keyframe_index > last) << "keyframes not ascending";
        last = k.keyframe_index;
        const Keyframe& kf = map.keyframes()[k.keyframe_index];
        EXPECT_EQ(k.id, kf.id);
        EXPECT_EQ(k.origin_W, kf.T_W_S.translation());
        EXPECT_EQ(k.occupied.support, kf.occupied.support);
        ASSERT_EQ(k.occupied.size(), k.occupied_index.size());
        ASSERT_EQ(k.free.size(), k.free_index.size());
        EXPECT_FALSE(k.occupied.empty() && k.free.empty());
        for (std::size_t i = 0; i < k.occupied.size(); ++i) {
          got.insert({k.keyframe_index, 0, k.occupied_index[i]});
          EXPECT_EQ(std::memcmp(&k.occupied.components[i], &kf.occupied.components[k.occupied_index[i]], sizeof(GaussianComponent)), 0);
        }
        for (std::size_t i = 0; i < k.free.size(); ++i) got.insert({k.keyframe_index, 1, k.free_index[i]});
      }
      EXPECT_EQ(sm.component_count(), got.size());
      brute_force(map, boxes, want, graze);
      total_hits += want.size();
      for (const auto& w : want) {
        if (!got.count(w)) {
          EXPECT_TRUE(graze.count(w)) << "missed keyframe " << std::get<0>(w) << " free " << std::get<1>(w) << " #" << std::get<2>(w);
        }
      }
      for (const auto& g : got) {
        if (!want.count(g)) {
          EXPECT_TRUE(graze.count(g)) << "extra keyframe " << std::get<0>(g) << " #" << std::get<2>(g);
        }
      }
    }
  }
  EXPECT_GT(total_hits, 10000u);  // the queries select real work
}

TEST_P(GmmMapSubmap, KdTreeEqualsBruteForceAsKeyframesArrive) { check_against_brute_force(GetParam(), SubmapCandidates::KdTree); }
TEST_P(GmmMapSubmap, KeyframeOriginsEqualsBruteForceAsKeyframesArrive) {
  check_against_brute_force(GetParam(), SubmapCandidates::KeyframeOrigins);
}

INSTANTIATE_TEST_SUITE_P(Backends, GmmMapSubmap, ::testing::ValuesIn(test::backend_cases()), test::backend_case_name);

TEST(GmmMap, RadiusCandidatesCoverEveryMeanWithinReach) {
  std::mt19937 rng(4);
  GmmMap map;
  for (std::uint64_t id = 0; id < 30; ++id) map.add(random_keyframe(rng, id, 30.0f, 5.0));
  Box b;
  b.min = {-1.0f, -8.0f, -3.0f};
  b.max = {1.0f, 8.0f, 3.0f};
  const Box boxes[] = {b};
  const auto cand = map.radius_candidates(boxes);
  const double r = 0.5 * double(b.size().norm()) + 2.0 * 5.0 + double(map.config().box_margin_m);
  const Eigen::Vector3d c = (0.5f * (b.min + b.max)).cast<double>();
  std::vector<std::uint32_t> want;
  std::uint32_t g = 0;
  for (const auto& k : map.keyframes())
    for (const Gmm* gm : {&k.occupied, &k.free})
      for (const auto& comp : gm->components) {
        if ((comp.mean_vec().cast<double>() - c).norm() < r * (1 - 1e-6)) want.push_back(g);
        ++g;
      }
  for (auto w : want) EXPECT_TRUE(std::binary_search(cand.begin(), cand.end(), w)) << w;
  EXPECT_GT(want.size(), 500u);
  EXPECT_LE(cand.size(), want.size() + 5);  // at most the few on the nudged boundary beyond
}

TEST(GmmMap, KeyframePolicyUsesTheBox) {
  GmmMap map;
  EXPECT_TRUE(map.is_new_keyframe(Eigen::Vector3d(0, 0, 0)));
  Keyframe k;
  k.id = 1;
  k.T_W_S.translation() = Eigen::Vector3d(10, 10, 1);
  map.add(k);
  EXPECT_FALSE(map.is_new_keyframe(Eigen::Vector3d(10, 10, 1)));
  EXPECT_FALSE(map.is_new_keyframe(Eigen::Vector3d(12, 8, 2)));        // on the box corner: inside (closed)
  EXPECT_TRUE(map.is_new_keyframe(Eigen::Vector3d(12.01, 10, 1)));     // beyond hx = 2
  EXPECT_TRUE(map.is_new_keyframe(Eigen::Vector3d(10, 10, 2.01)));     // beyond hz = 1
  EXPECT_FALSE(map.is_new_keyframe(Eigen::Vector3d(11.9, 11.9, 0.1)));
  Pose p = Pose::Identity();
  p.translation() = Eigen::Vector3d(10, 10, 0.2);
  EXPECT_FALSE(map.is_new_keyframe(p));
  // Duplicate ids and non-finite content are refused.
  EXPECT_THROW(map.add(k), std::invalid_argument);
  Keyframe bad;
  bad.id = 2;
  bad.occupied.components.push_back(component_at({std::nanf(""), 0, 0}));
  EXPECT_THROW(map.add(bad), std::invalid_argument);
  EXPECT_EQ(map.size(), 1u);
  EXPECT_EQ(map.component_count(), 0u);
  EXPECT_THROW((void)map.is_new_keyframe(Eigen::Vector3d(std::nan(""), 0, 0)), std::invalid_argument);
  SensorModel sensor;
  sensor.r_max_m = -1;
  EXPECT_THROW(GmmMap(GmmMapConfig{}, sensor), std::invalid_argument);
}

TEST(GmmMap, EmptyMapAndBoxes) {
  rt::Runtime runtime(rt::RuntimeOptions{rt::BackendChoice::Cpu});
  GmmMap map;
  Box b;
  b.max = {1, 1, 1};
  const Box boxes[] = {b};
  EXPECT_TRUE(map.submap(runtime, boxes).keyframes.empty());
  std::mt19937 rng(1);
  map.add(random_keyframe(rng, 0, 1.0f, 5.0));
  EXPECT_TRUE(map.submap(runtime, {}).keyframes.empty());
  EXPECT_FALSE(map.submap(runtime, boxes).keyframes.empty());
}

}  // namespace
}  // namespace gmmx
