// The onboard module (pipeline/onboard/onboard.h) apart from the simulator: driven by a fixed list of
// recorded frames and vehicle states it gives the same keyframes, messages and plans as inside the
// harness; its configuration and interface errors; the completion rule on box-room.
#include <cmath>
#include <limits>
#include <variant>

#include <gtest/gtest.h>

#include "pipeline/explore/explorer.h"
#include "pipeline/sim/ray_caster.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

struct PlanEvent {
  planner::State state;
  planner::PlanResult result;
};
using Event = std::variant<Frame, PlanEvent>;

struct Recording {
  std::vector<Event> events;
  std::vector<std::vector<std::uint8_t>> keyframe_messages;  ///< the harness's GMM map, encoded
  std::uint64_t bytes_sent = 0;
  std::size_t og_known_cells = 0;
  onboard::OnboardConfig onboard;
  double start_free_radius_m = 0.0;
};

/// A short harness run in the cave that records every frame and planning round in order.
Recording record_run(onboard::MapMode mode, double duration_s) {
  static const sim::World world = sim::load_world("cave", 1);
  rt::Runtime runtime(test::cpu_options(2));
  explore::ExplorerConfig config;
  config.onboard.mode = mode;
  config.duration_s = duration_s;
  config.after_complete = explore::AfterComplete::Continue;
  config.link_version = link::kVersion;  // the ledger then counts the outbox's own (v1) bytes
  explore::Explorer explorer(runtime, world, world.starts.front(), config);
  Recording rec;
  explorer.set_observer({[&](const Frame& f) { rec.events.emplace_back(f); },
                         [&](const planner::State& s, const planner::PlanResult& r) {
                           rec.events.emplace_back(PlanEvent{s, r});
                         }});
  explorer.run();
  for (const Keyframe& kf : explorer.gmm_map().keyframes()) rec.keyframe_messages.push_back(encode_keyframe(kf));
  rec.bytes_sent = explorer.ledger().total_bytes(onboard::to_string(mode));
  rec.og_known_cells = explorer.og_map().global().known_cells();
  rec.onboard = explorer.config().onboard;
  const sim::RayCaster caster(world.mesh);
  rec.start_free_radius_m = std::min(config.start_free_radius_m,
                                     static_cast<double>(caster.closest_distance(world.starts.front().position_m.cast<float>(), 10.0f)));
  return rec;
}

void expect_same_plan(const planner::PlanResult& a, const planner::PlanResult& b, std::size_t round) {
  ASSERT_EQ(a.chosen, b.chosen) << "round " << round;
  EXPECT_EQ(a.stopped, b.stopped) << "round " << round;
  ASSERT_EQ(a.scores.size(), b.scores.size());
  for (std::size_t i = 0; i < a.scores.size(); ++i) {
    EXPECT_EQ(a.scores[i].feasible, b.scores[i].feasible) << "round " << round << " candidate " << i;
    EXPECT_EQ(a.scores[i].objective, b.scores[i].objective) << "round " << round << " candidate " << i;
  }
  EXPECT_EQ(a.start_frontier_distance_m, b.start_frontier_distance_m) << "round " << round;
}

class OnboardReplay : public ::testing::TestWithParam<onboard::MapMode> {};

TEST_P(OnboardReplay, RecordedFramesGiveTheHarnesssKeyframesMessagesAndPlans) {
  const Recording rec = record_run(GetParam(), 25.0);
  rt::Runtime runtime(test::cpu_options(1));  // another thread count: step mode does not depend on it
  const Frame* first = nullptr;
  for (const Event& e : rec.events)
    if ((first = std::get_if<Frame>(&e))) break;
  ASSERT_NE(first, nullptr);
  onboard::Onboard robot(runtime, rec.onboard, first->T_W_S.translation());
  robot.declare_free(first->T_W_S.translation(), rec.start_free_radius_m);
  std::size_t frames = 0, rounds = 0;
  std::uint64_t bytes = 0;
  std::vector<std::vector<std::uint8_t>> keyframe_messages;
  for (const Event& e : rec.events) {
    if (const Frame* f = std::get_if<Frame>(&e)) {
      const onboard::InsertReport report = robot.insert(*f);
      EXPECT_EQ(report.rays + report.dropped,
                static_cast<std::size_t>(f->points.cols() + f->no_return_dirs.cols()));
      for (auto& m : robot.take_outbox()) {
        bytes += m.bytes.size();
        if (m.kind == link::MessageKind::Keyframe) keyframe_messages.push_back(std::move(m.bytes));
      }
      ++frames;
    } else {
      const PlanEvent& p = std::get<PlanEvent>(e);
      expect_same_plan(robot.plan(p.state), p.result, rounds);
      ++rounds;
    }
  }
  EXPECT_EQ(frames, 251u);  // 25 s at 10 Hz, t = 0 included
  EXPECT_EQ(rounds, 26u);   // 1 Hz
  EXPECT_EQ(bytes, rec.bytes_sent);
  EXPECT_EQ(keyframe_messages, rec.keyframe_messages);
  EXPECT_EQ(robot.og_map().global().known_cells(), rec.og_known_cells);
  if (GetParam() == onboard::MapMode::Mcg) {
    EXPECT_GE(keyframe_messages.size(), 3u);  // the vehicle moved through several keyframe boxes
  } else {
    EXPECT_GT(rec.og_known_cells, 10000u);
  }
}

INSTANTIATE_TEST_SUITE_P(Modes, OnboardReplay, ::testing::Values(onboard::MapMode::Mcg, onboard::MapMode::Og),
                         [](const ::testing::TestParamInfo<onboard::MapMode>& p) { return onboard::to_string(p.param); });

onboard::OnboardConfig small_config() {
  onboard::OnboardConfig c;
  c.bounds = Box{Eigen::Vector3f(-10, -10, -3), Eigen::Vector3f(10, 10, 3)};
  return c;
}

TEST(Onboard, RefusesBadConfigurationsAndInputs) {
  rt::Runtime runtime(test::cpu_options(1));
  auto refuses = [&](auto edit) {
    onboard::OnboardConfig c = small_config();
    edit(c);
    EXPECT_THROW(onboard::Onboard(runtime, c, Eigen::Vector3d::Zero()), std::invalid_argument);
  };
  refuses([](onboard::OnboardConfig& c) { c.bounds = Box{}; });
  refuses([](onboard::OnboardConfig& c) { c.bounds.max.x() = -20.0f; });
  refuses([](onboard::OnboardConfig& c) { c.bounds.min.z() = std::numeric_limits<float>::quiet_NaN(); });
  refuses([](onboard::OnboardConfig& c) { c.sensor.r_max_m = 0.0; });
  refuses([](onboard::OnboardConfig& c) { c.sensor.p_hit = 0.3; });
  refuses([](onboard::OnboardConfig& c) { c.resample_ratio = -1.0; });
  refuses([](onboard::OnboardConfig& c) { c.complete_after_rounds = 0; });
  EXPECT_THROW(onboard::Onboard(runtime, small_config(), Eigen::Vector3d(std::nan(""), 0, 0)), std::invalid_argument);

  onboard::Onboard robot(runtime, small_config(), Eigen::Vector3d::Zero());
  Frame f;
  f.T_W_S.translation().x() = std::numeric_limits<double>::infinity();
  EXPECT_THROW((void)robot.prepare(f), std::invalid_argument);
  EXPECT_THROW(robot.declare_free(Eigen::Vector3d::Zero(), -1.0), std::invalid_argument);
  // An empty scan at a new place is a keyframe with nothing in it: no ray, empty mixtures of
  // support 0, and its (small) message in the outbox.
  const onboard::InsertReport r = robot.insert(Frame{});
  EXPECT_EQ(r.rays, 0u);
  ASSERT_TRUE(r.keyframe);
  ASSERT_EQ(robot.gmm_map().size(), 1u);
  EXPECT_EQ(robot.gmm_map().keyframes().front().occupied.support, 0u);
  EXPECT_EQ(robot.gmm_map().component_count(), 0u);
  const auto out = robot.take_outbox();
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out.front().kind, link::MessageKind::Keyframe);
  EXPECT_TRUE(robot.take_outbox().empty());
  EXPECT_THROW(onboard::parse_mode("octomap"), std::invalid_argument);
  EXPECT_THROW(onboard::parse_non_keyframes("all"), std::invalid_argument);
}

TEST(Onboard, SplitsOnceAndItsRaysFollowTheGmmSplit) {
  rt::Runtime runtime(test::cpu_options(2));
  onboard::Onboard robot(runtime, small_config(), Eigen::Vector3d::Zero());
  Frame f;
  f.T_W_S.translation() = Eigen::Vector3d(0.5, -0.25, 0.1);
  f.points.resize(3, 6);
  f.points << 1, 4.999f, 5.0f, 7, 0, std::nanf(""),  //
      0, 0, 0, 1, 0, 0,                                 //
      0, 0, 0, 0, 0.0005f, 0;
  f.no_return_dirs.resize(3, 1);
  f.no_return_dirs << 0, 0, 1;
  const onboard::PreparedScan s = robot.prepare(f);
  // Occupied: the returns inside r_max = 5 m; free: the far ones and the no-return beam at r_max; the
  // 0.5 mm return (below min_range_m) and the NaN are dropped by both.
  EXPECT_EQ(s.split.occupied.cols(), 2);
  EXPECT_EQ(s.split.free.cols(), 3);
  ASSERT_EQ(s.rays.ray_count(), 5u);
  EXPECT_EQ(s.rays.dropped, 2u);
  std::size_t hits = 0;
  for (std::size_t i = 0; i < s.rays.ray_count(); ++i) {
    hits += s.rays.occupied[i];
    const Eigen::Vector3f end(s.rays.endpoints_m[3 * i], s.rays.endpoints_m[3 * i + 1], s.rays.endpoints_m[3 * i + 2]);
    const float range = (end - f.T_W_S.translation().cast<float>()).norm();
    if (!s.rays.occupied[i]) {
      EXPECT_NEAR(range, 5.0f, 1e-5f);
    }
  }
  EXPECT_EQ(hits, 2u);
}

TEST(Explore, ParseBoundsRefusesBadValues) {
  const Box b = explore::parse_bounds("-1,-2,-3,4,5,6.5");
  EXPECT_EQ(b.min, Eigen::Vector3f(-1, -2, -3));
  EXPECT_EQ(b.max, Eigen::Vector3f(4, 5, 6.5f));
  for (const char* bad : {"", "1,2,3,4,5", "1,2,3,4,5,6,7", "0,0,0,1,1,x", "0,0,0,1,1,nan", "0,0,0,1,inf,1",
                          "5,0,0,1,1,1", "0,0,0,1,1,0", "0,0,0,1e30,1,1", "0,,0,1,1,1", "0,0,0,1,1,1,"})
    EXPECT_THROW(explore::parse_bounds(bad), std::invalid_argument) << bad;
  EXPECT_THROW(explore::parse_after_complete("land"), std::invalid_argument);
}

TEST(Explore, BoundsAreTheGeofenceOfFrontiersAndPaths) {
  const sim::World world = sim::load_world("box-room", 1);
  rt::Runtime runtime(test::cpu_options(2));
  explore::ExplorerConfig config;
  config.duration_s = 40.0;
  config.after_complete = explore::AfterComplete::Continue;
  const sim::StartPose& start = world.starts.front();
  // A 4 m wide slab of the room around the start.
  const Eigen::Vector3f p = start.position_m.cast<float>();
  config.bounds = Box{Eigen::Vector3f(p.x() - 2.0f, world.bounds.min.y(), world.bounds.min.z()),
                      Eigen::Vector3f(p.x() + 2.0f, world.bounds.max.y(), world.bounds.max.z())};
  explore::Explorer explorer(runtime, world, start, config);
  while (explorer.step()) {
  }
  EXPECT_EQ(explorer.bounds().min, config.bounds->min);
  const RunSummary s = explorer.summary();
  EXPECT_EQ(s.collisions, 0);
  // Explored volume is measured inside the bounds only: at most the slab's volume.
  EXPECT_LE(s.explored_m3, static_cast<double>(config.bounds->volume()) + 1e-6);
  EXPECT_GT(s.explored_m3, 0.3 * static_cast<double>(config.bounds->volume()));

  explore::ExplorerConfig outside = config;
  outside.bounds = Box{Eigen::Vector3f(100, 100, 0), Eigen::Vector3f(110, 110, 3)};
  EXPECT_THROW(explore::Explorer(runtime, world, start, outside), std::invalid_argument);
  explore::ExplorerConfig inverted = config;
  inverted.bounds = Box{Eigen::Vector3f(1, 1, 1), Eigen::Vector3f(0, 2, 2)};
  EXPECT_THROW(explore::Explorer(runtime, world, start, inverted), std::invalid_argument);
}

TEST(Explore, CompletionStopsTheRunOrFliesHome) {
  const sim::World world = sim::load_world("box-room", 1);
  const sim::StartPose& start = world.starts.front();
  rt::Runtime runtime(test::cpu_options(2));
  explore::ExplorerConfig config;
  config.duration_s = 400.0;
  explore::Explorer stop(runtime, world, start, config);
  const RunSummary s = stop.run();
  // The room is closed and small: every frontier is cleared or given up long before 400 s.
  ASSERT_GE(s.complete_t_s, 0.0);
  EXPECT_LT(s.duration_s, 400.0);
  EXPECT_NEAR(s.duration_s, s.complete_t_s, 1e-9);  // stop: the run ends at the completing round
  EXPECT_FALSE(s.stopped_early);
  EXPECT_EQ(s.collisions, 0);
  EXPECT_TRUE(stop.onboard().exploration_complete());
  // Most of the room's 12 x 8 x 3 m minus the pillar is known by then: all of the reachable free space
  // (the cells no wall overlaps, pipeline/sim/reachable.h), which was covered in order before.
  EXPECT_GT(s.explored_m3, 0.75 * 12.0 * 8.0 * 3.0);
  EXPECT_GT(s.reachable_m3, 0.7 * 12.0 * 8.0 * 3.0);
  EXPECT_GE(s.coverage_end, 0.99);
  for (std::size_t i = 0; i + 1 < s.time_to_coverage_s.size(); ++i) {
    EXPECT_GE(s.time_to_coverage_s[i], 0.0) << RunSummary::kCoverageLevels[i];
    EXPECT_LE(s.time_to_coverage_s[i], s.time_to_coverage_s[i + 1]);
  }
  EXPECT_LE(s.time_to_coverage_s.back(), s.complete_t_s);

  config.after_complete = explore::AfterComplete::Return;
  explore::Explorer home(runtime, world, start, config);
  Eigen::Vector3d last = Eigen::Vector3d::Constant(std::nan(""));
  double farthest = 0.0;
  home.set_observer({[&](const Frame& f) {
                       last = f.T_W_S.translation();
                       farthest = std::max(farthest, (last - start.position_m).norm());
                     },
                     {}});
  const RunSummary r = home.run();
  EXPECT_NEAR(r.complete_t_s, s.complete_t_s, 1e-9);  // the same run until then
  ASSERT_TRUE(r.returned_home) << "ended at t = " << r.duration_s;
  EXPECT_GT(r.duration_s, r.complete_t_s);
  EXPECT_EQ(r.collisions, 0);
  EXPECT_TRUE(home.onboard().returning_home());
  EXPECT_GT(farthest, 3.0);  // it had gone somewhere, and came back
  EXPECT_LE((last - start.position_m).norm(), config.home_radius_m + 0.05);
}

}  // namespace
}  // namespace gmmx
