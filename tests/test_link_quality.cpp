// Base-station map quality (pipeline/explore/link_quality.h): the AUC against a hand-made ground
// truth equals a brute-force Mann-Whitney count over the observed cells, the entropy reduction a
// direct sum over the reconstruction, a displaced or empty map scores worse, and the coding parser.
#include <cmath>

#include <gtest/gtest.h>

#include "pipeline/explore/link_quality.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/reconstruction.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx::explore {
namespace {

GaussianComponent component(const Eigen::Vector3f& mean, const Eigen::Vector3f& sd, float weight) {
  GaussianComponent g{};
  g.set_mean(mean);
  g.set_cov(sd.cwiseProduct(sd).asDiagonal());
  g.weight = weight;
  return g;
}

/// A keyframe at the origin seeing a wall at x = wall_x (a thin disc), and the free space before it.
Keyframe wall_keyframe(float wall_x, std::uint64_t id) {
  Keyframe k;
  k.id = id;
  k.T_W_S = Pose::Identity();
  k.occupied.components = {component({wall_x, 0.0f, 0.0f}, {0.01f, 0.5f, 0.5f}, 1.0f)};
  k.occupied.support = 4000;
  k.free.components = {component({0.5f * wall_x, 0.0f, 0.0f}, {0.4f, 0.3f, 0.3f}, 1.0f)};
  k.free.support = 1000;
  return k;
}

/// Ground truth: the wall's cells (x in [2.0, 2.2)) occupied, every cell in front of it free.
OccupancyTruth wall_truth() {
  OccupancyTruth t;
  t.bounds = {Eigen::Vector3f(-1.0f, -2.0f, -2.0f), Eigen::Vector3f(3.0f, 2.0f, 2.0f)};
  t.resolution_m = 0.2f;
  auto free = std::make_shared<CellSet>();
  for (int x = -5; x < 15; ++x)
    for (int y = -10; y < 10; ++y)
      for (int z = -10; z < 10; ++z) {
        if (x == 10)
          t.occupied.insert({x, y, z});
        else if (x < 10)
          free->insert({x, y, z});
      }
  t.free = free;
  return t;
}

TEST(LinkQuality, AucAndEntropyMatchBruteForceOverTheReconstruction) {
  rt::Runtime runtime(test::cpu_options(2));
  const OccupancyTruth truth = wall_truth();
  GmmMap good, displaced, empty;
  good.add(wall_keyframe(2.1f, 1));
  displaced.add(wall_keyframe(1.1f, 1));
  Keyframe nothing = wall_keyframe(2.1f, 1);
  nothing.T_W_S.translation() = Eigen::Vector3d(40.0, 40.0, 40.0);  // every ray outside the bounds
  for (auto* g : {&nothing.occupied, &nothing.free})
    for (auto& c : g->components) c.mean[0] += 40.0f, c.mean[1] += 40.0f, c.mean[2] += 40.0f;
  empty.add(nothing);
  const GmmMap* maps[] = {&good, &good, &displaced, &empty};
  const auto q = map_quality(runtime, truth, maps, 7);
  ASSERT_EQ(q.size(), 4u);

  // The reference's reconstruction, redone here; the observed region and the scores by hand.
  LocalGridConfig gc;
  gc.resolution_m = truth.resolution_m;
  LocalGrid grid = LocalGrid::covering(truth.bounds, gc, SensorModel{});
  ReconstructionOptions ro;
  ro.seed = 7;
  (void)reconstruct_region(runtime, good, grid, ro);
  const GridView v = grid.view();
  std::vector<float> pos, neg;
  double entropy = 0.0;
  std::size_t known = 0;
  for (std::size_t i = 0; i < v.spec.cell_count(); ++i) {
    const double p = v.probability(i);
    entropy += v.known(i) ? -(p * std::log(p) + (1 - p) * std::log(1 - p)) : std::log(2.0);
    if (!v.known(i)) continue;
    ++known;
    const Eigen::Vector3i key = grid.origin_key() + v.spec.cell_coords(i);
    if (truth.occupied.contains(key)) pos.push_back(v.probability(i));
    if (truth.free->contains(key)) neg.push_back(v.probability(i));
  }
  double wins = 0.0;
  for (float a : pos)
    for (float b : neg) wins += a > b ? 1.0 : (a == b ? 0.5 : 0.0);
  const double auc = wins / (static_cast<double>(pos.size()) * static_cast<double>(neg.size()));
  EXPECT_EQ(q[0].occupied_cells, pos.size());
  EXPECT_EQ(q[0].free_cells, neg.size());
  EXPECT_EQ(q[0].known_cells, known);
  EXPECT_NEAR(q[0].auc, auc, 1e-12);
  EXPECT_NEAR(q[0].entropy_reduction_nats, static_cast<double>(v.spec.cell_count()) * std::log(2.0) - entropy, 1e-6 * entropy);
  EXPECT_GT(q[0].auc, 0.9);
  // The same map scores the same; a wall 1 m off scores worse; a map that sees nothing of the
  // bounds scores 0.5 and holds no information.
  EXPECT_EQ(q[1].auc, q[0].auc);
  EXPECT_LT(q[2].auc, q[0].auc - 0.1);
  EXPECT_EQ(q[3].auc, 0.5);
  EXPECT_EQ(q[3].known_cells, 0u);
  EXPECT_EQ(q[3].entropy_reduction_nats, 0.0);
  // The region comes from maps[0]: a reference that observes nothing cannot be scored.
  const GmmMap* unscorable[] = {&empty, &good};
  EXPECT_THROW((void)map_quality(runtime, truth, unscorable), std::invalid_argument);
}

TEST(LinkQuality, RateDistortionRowsCountTheMessages) {
  rt::Runtime runtime(test::cpu_options(2));
  const OccupancyTruth truth = wall_truth();
  const std::vector<Keyframe> keyframes = {wall_keyframe(2.1f, 1), wall_keyframe(2.05f, 2)};
  const link::KeyframeCoding codings[] = {link::KeyframeCoding{}, parse_coding("0.1,0.3,0.3,6,0.1")};
  const auto rows = rate_distortion(runtime, truth, keyframes, codings, 3);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0].bytes, 2 * link::keyframe_message_bytes(1, 1));
  std::size_t v2_bytes = 0;
  for (const auto& k : keyframes) v2_bytes += link::encode_keyframe_v2(k, codings[1]).size();
  EXPECT_EQ(rows[2].bytes, v2_bytes);
  EXPECT_EQ(rows[2].components, 4u);
  EXPECT_DOUBLE_EQ(rows[2].bits_per_component, 8.0 * static_cast<double>(v2_bytes) / 4.0);
  EXPECT_GT(rows[1].quality.auc, 0.9);
  EXPECT_EQ(to_json(rows).size(), 3u);
}

TEST(LinkQuality, ParsesCodings) {
  const link::KeyframeCoding both = parse_coding("0.05,0.2,0.2,8,0.05");
  EXPECT_EQ(both.occupied, both.free);
  EXPECT_EQ(both.occupied, (link::Quantisation{0.05, 0.2, 0.2, 8, 0.05}));
  const link::KeyframeCoding split = parse_coding("0.05,0.2,0.2,8/0.1,0.3,0.3,6,0.1");
  EXPECT_EQ(split.occupied, (link::Quantisation{0.05, 0.2, 0.2, 8, 0.0}));
  EXPECT_EQ(split.free, (link::Quantisation{0.1, 0.3, 0.3, 6, 0.1}));
  EXPECT_EQ(parse_coding(to_string(split)), split);
  EXPECT_THROW((void)parse_coding("0.05,0.2,0.2"), std::invalid_argument);
  EXPECT_THROW((void)parse_coding("0.05,0.2,x,8"), std::invalid_argument);
  EXPECT_THROW((void)parse_coding("0.05,0.2,0.2,8.5"), std::invalid_argument);
  EXPECT_THROW((void)parse_coding("0,0.2,0.2,8"), std::invalid_argument);  // Quantisation::validate
}

}  // namespace
}  // namespace gmmx::explore
