// The team's transport-free parts (docs/team.md): the keyframe store's idempotent merge and gaps,
// the fault injector, the coordination of a plan with peers' states, the onboard module's merge of
// peers' keyframes, the explorer's team hooks, and the base station's grid being independent of the
// arrival order.
#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include "pipeline/explore/explorer.h"
#include "pipeline/map/link.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/onboard/coordination.h"
#include "pipeline/team/keyframe_store.h"
#include "pipeline/team/team_map.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

using team::KeyframeMessage;
using team::KeyframeStore;

/// The keyframe messages and the frames of a short exploration of the cave (one robot's outbox).
struct Outbox {
  std::vector<onboard::OutboxMessage> messages;
  Eigen::Vector3d home = Eigen::Vector3d::Zero();
  onboard::OnboardConfig onboard;
};

const Outbox& cave_outbox() {
  static const Outbox out = [] {
    const sim::World world = sim::load_world("cave", 1);
    rt::Runtime runtime(test::cpu_options(2));
    explore::ExplorerConfig config;
    config.duration_s = 40.0;
    config.after_complete = explore::AfterComplete::Continue;
    explore::Explorer explorer(runtime, world, world.starts.front(), config);
    Outbox o;
    explore::ExplorerHooks hooks;
    hooks.message = [&](const onboard::OutboxMessage& m) { o.messages.push_back(m); };
    explorer.set_hooks(hooks);
    explorer.run();
    o.home = world.starts.front().position_m;
    o.onboard = explorer.config().onboard;
    return o;
  }();
  return out;
}

KeyframeMessage message_of(std::uint32_t robot, const onboard::OutboxMessage& m) {
  const Keyframe kf = decode_keyframe(m.bytes);
  return {robot, m.id, m.t, kf.T_W_S.translation(), false, m.bytes};
}

TEST(TeamKeyframeId, EncodesRobotAndIdAndRefusesOutOfRange) {
  EXPECT_EQ(team::team_keyframe_id(0, 0), std::uint64_t{1} << 40);
  EXPECT_EQ(team::team_keyframe_id(3, 17), (std::uint64_t{4} << 40) | 17u);
  EXPECT_THROW(team::team_keyframe_id(team::kMaxRobotId + 1, 0), std::invalid_argument);
  EXPECT_THROW(team::team_keyframe_id(0, team::kMaxKeyframeId + 1), std::invalid_argument);
}

TEST(KeyframeStore, DuplicatedAndReorderedDeliveryGivesTheSameStoreAndGrid) {
  const Outbox& o = cave_outbox();
  ASSERT_GE(o.messages.size(), 4u);
  std::vector<KeyframeMessage> clean;
  for (std::uint32_t robot : {0u, 5u})
    for (const auto& m : o.messages) clean.push_back(message_of(robot, m));
  KeyframeStore in_order;
  for (const auto& m : clean) EXPECT_EQ(in_order.insert(m), KeyframeStore::Insert::New);

  std::vector<KeyframeMessage> noisy = clean;
  noisy.insert(noisy.end(), clean.begin(), clean.begin() + 3);  // three duplicates
  std::mt19937 shuffle(7);
  std::shuffle(noisy.begin(), noisy.end(), shuffle);
  KeyframeStore shuffled;
  std::size_t fresh = 0;
  for (const auto& m : noisy) fresh += shuffled.insert(m) == KeyframeStore::Insert::New ? 1 : 0;
  EXPECT_EQ(fresh, clean.size());
  EXPECT_EQ(shuffled.duplicates(), 3u);
  ASSERT_EQ(shuffled.size(), in_order.size());
  for (auto a = in_order.entries().begin(), b = shuffled.entries().begin(); a != in_order.entries().end(); ++a, ++b) {
    EXPECT_EQ(a->first, b->first);
    EXPECT_EQ(a->second.message.payload, b->second.message.payload);
    EXPECT_EQ(a->second.keyframe.id, team::team_keyframe_id(a->first.first, a->first.second));
  }
  EXPECT_TRUE(shuffled.missing(0, o.messages.size()).empty());
  EXPECT_EQ(shuffled.count(5), o.messages.size());

  // The base station's reconstruction depends on the keyframes held, not on their arrival.
  rt::Runtime runtime(test::cpu_options(2));
  const Box box{(o.home - Eigen::Vector3d(6, 6, 3)).cast<float>(), (o.home + Eigen::Vector3d(6, 6, 3)).cast<float>()};
  const LocalGrid ga = team::reconstruct_team_map(runtime, team::team_map(in_order), box, 0.2f, 1);
  const LocalGrid gb = team::reconstruct_team_map(runtime, team::team_map(shuffled), box, 0.2f, 1);
  EXPECT_EQ(team::grid_digest(ga), team::grid_digest(gb));
  EXPECT_GT(std::count(ga.observed().begin(), ga.observed().end(), std::uint8_t{1}), 1000);
  // ... and a store missing a keyframe (both robots' copies of keyframe 0) reconstructs another grid.
  KeyframeStore partial;
  for (const auto& m : clean)
    if (m.keyframe_id != 0) partial.insert(m);
  EXPECT_NE(team::grid_digest(team::reconstruct_team_map(runtime, team::team_map(partial), box, 0.2f, 1)),
            team::grid_digest(ga));
}

TEST(KeyframeStore, MissingListsTheGapsAndTheReportedTail) {
  const Outbox& o = cave_outbox();
  ASSERT_GE(o.messages.size(), 6u);
  KeyframeStore s;
  for (std::size_t i : {0u, 2u, 5u}) s.insert(message_of(1, o.messages[i]));
  EXPECT_EQ(s.missing(1), (std::vector<std::uint64_t>{1, 3, 4}));
  EXPECT_EQ(s.missing(1, 8), (std::vector<std::uint64_t>{1, 3, 4, 6, 7}));
  EXPECT_EQ(s.missing(9, 3), (std::vector<std::uint64_t>{0, 1, 2}));
  EXPECT_EQ(s.robots(), std::vector<std::uint32_t>{1});
}

TEST(KeyframeStore, ConflictsKeepTheFirstAndBadMessagesChangeNothing) {
  const Outbox& o = cave_outbox();
  KeyframeStore s;
  ASSERT_EQ(s.insert(message_of(2, o.messages[0])), KeyframeStore::Insert::New);
  KeyframeMessage other = message_of(2, o.messages[1]);
  other.keyframe_id = 3;
  EXPECT_THROW(s.insert(other), std::invalid_argument);  // the payload says id 1
  KeyframeMessage corrupt = message_of(2, o.messages[1]);
  corrupt.payload[corrupt.payload.size() / 2] ^= 0x40;
  EXPECT_THROW(s.insert(corrupt), LinkError);
  KeyframeMessage moved = message_of(2, o.messages[1]);
  moved.sensor_origin.x() += 1.0;
  EXPECT_THROW(s.insert(moved), std::invalid_argument);
  KeyframeMessage late = message_of(2, o.messages[1]);
  late.t_s += 0.5;
  EXPECT_THROW(s.insert(late), std::invalid_argument);
  EXPECT_EQ(s.size(), 1u);
  KeyframeMessage same_id = message_of(2, o.messages[0]);
  same_id.payload = o.messages[1].bytes;  // stored (2, 0) already: a differing payload is a conflict
  EXPECT_EQ(s.insert(same_id), KeyframeStore::Insert::Conflict);
  EXPECT_EQ(s.conflicts(), 1u);
  EXPECT_EQ(s.find(2, 0)->message.payload, o.messages[0].bytes);
}

TEST(FaultQueue, DropsAtTheConfiguredRateAndReordersAPermutation) {
  team::FaultConfig f;
  f.drop_rate = 0.3;
  f.seed = 11;
  team::FaultQueue<int> drop(f, 0);
  constexpr int kN = 10000;
  int sent = 0;
  for (int i = 0; i < kN; ++i) sent += static_cast<int>(drop.push(i, static_cast<std::uint64_t>(i)).size());
  // Binomial(10000, 0.7): standard deviation 46, so +-4 sd is +-184.
  EXPECT_NEAR(sent, 7000, 184);
  // A resend is another attempt, decided afresh: about 30 % of the dropped are dropped again.
  int again = 0, dropped = 0;
  for (int i = 0; i < kN; ++i)
    if (team::fault_uniform(11, 0, static_cast<std::uint64_t>(i), 0, 0) < 0.3) {
      ++dropped;
      again += team::fault_uniform(11, 0, static_cast<std::uint64_t>(i), 1, 0) < 0.3 ? 1 : 0;
    }
  EXPECT_NEAR(static_cast<double>(again) / dropped, 0.3, 0.04);

  team::FaultConfig r;
  r.reorder_window = 3;
  r.duplicate_rate = 0.2;
  team::FaultQueue<int> q(r, 1);
  std::vector<int> out;
  for (int i = 0; i < 200; ++i)
    for (int v : q.push(i, static_cast<std::uint64_t>(i))) out.push_back(v);
  EXPECT_LE(q.held(), 3u);
  for (int v : q.flush()) out.push_back(v);
  std::vector<int> sorted = out;
  std::sort(sorted.begin(), sorted.end());
  sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
  std::vector<int> all(200);
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(sorted, all);                       // nothing lost
  EXPECT_GT(out.size(), 220u);                  // ~40 duplicates
  EXPECT_LT(out.size(), 260u);
  EXPECT_FALSE(std::is_sorted(out.begin(), out.end()));  // reordered
  team::FaultQueue<int> q2(r, 1);
  std::vector<int> out2;
  for (int i = 0; i < 200; ++i)
    for (int v : q2.push(i, static_cast<std::uint64_t>(i))) out2.push_back(v);
  for (int v : q2.flush()) out2.push_back(v);
  EXPECT_EQ(out, out2);  // repeatable

  team::FaultConfig bad;
  bad.drop_rate = 1.0;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad.drop_rate = 0.0;
  bad.reorder_window = -1;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

/// A plan from `start` whose every candidate is feasible with objective = forward speed (the planner
/// would fly straight ahead at full speed).
planner::PlanResult plan_all_feasible(const planner::State& start) {
  planner::PlanResult r;
  r.candidates = planner::build_action_space(start, planner::PrimitiveLibraryConfig{});
  r.scores.resize(r.candidates.size());
  for (std::size_t i = 0; i < r.candidates.size(); ++i) {
    r.scores[i].feasible = true;
    r.scores[i].objective = r.candidates[i].action.v_x_mps - 0.1 * std::abs(r.candidates[i].action.v_z_mps);
    if (r.chosen < 0 || r.scores[i].objective > r.scores[static_cast<std::size_t>(r.chosen)].objective)
      r.chosen = static_cast<int>(i);
  }
  r.trajectory = r.candidates[static_cast<std::size_t>(r.chosen)].primitive;
  return r;
}

/// Fine-sampled (10 ms) distance of a candidate's path and stopping path to point q.
double fine_distance(const planner::Candidate& c, const Eigen::Vector3d& q) {
  double d = 1e9;
  for (double t = 0.0; t <= c.primitive.duration_s(); t += 0.01)
    d = std::min(d, (c.primitive.derivative(0, t).head<3>() - q).norm());
  for (double t = 0.0; t <= c.stopping_path_duration_s(); t += 0.01) d = std::min(d, (c.stopping_path_position(t) - q).norm());
  return d;
}

TEST(Coordination, SeparationExcludesPathsNearAPeerAndTheBestOtherIsChosen) {
  const planner::State start = planner::State::hover(Eigen::Vector3d(0, 0, 1), 0.0);
  planner::PlanResult r = plan_all_feasible(start);
  const planner::Candidate straight = r.candidates[static_cast<std::size_t>(r.chosen)];
  onboard::PeerState peer;
  peer.id = 1;
  // 2.5 m ahead on the straight path's line, beyond the separation from the start.
  const Eigen::Vector3d ahead = straight.primitive.derivative(0, straight.primitive.duration_s()).head<3>() - start.position;
  peer.position = start.position + 2.5 * ahead.normalized();
  onboard::CoordinationConfig cfg;
  cfg.self_id = 0;
  cfg.spread_radius_m = 0.0;
  const auto rep = onboard::coordinate(r, start, std::vector{peer}, cfg, 3.0);
  EXPECT_GT(rep.excluded, 0u);
  EXPECT_TRUE(rep.rechosen);
  ASSERT_GE(r.chosen, 0);
  // Every remaining candidate keeps the separation (between the 0.25 s samples a path moves at most
  // 0.25 m, so within 0.15 m of it); every excluded one breaks it.
  planner::PlanResult ref = plan_all_feasible(start);
  double best = -1e9;
  int best_i = -1;
  for (std::size_t i = 0; i < r.candidates.size(); ++i) {
    const double d = fine_distance(r.candidates[i], peer.position);
    if (r.scores[i].feasible) {
      EXPECT_GE(d, cfg.separation_m - 0.15) << i;
      if (ref.scores[i].objective > best) best = ref.scores[i].objective, best_i = static_cast<int>(i);
    } else {
      EXPECT_LT(d, cfg.separation_m) << i;
    }
  }
  EXPECT_EQ(r.chosen, best_i);
  EXPECT_EQ(r.trajectory.end_rate(), r.candidates[static_cast<std::size_t>(best_i)].primitive.end_rate());
}

TEST(Coordination, APeerAlreadyCloseLetsTheRobotMoveAwayAndRightOfWayGoesToTheLowerId) {
  const planner::State start = planner::State::hover(Eigen::Vector3d(0, 0, 1), 0.0);
  onboard::CoordinationConfig cfg;
  cfg.spread_radius_m = 0.0;
  onboard::PeerState close;
  close.id = 1;
  close.position = Eigen::Vector3d(1.0, 0, 1);  // 1 m ahead: closer than the 2 m separation
  planner::PlanResult r = plan_all_feasible(start);
  onboard::coordinate(r, start, std::vector{close}, cfg, 3.0);
  ASSERT_GE(r.chosen, 0) << "a robot closer than the separation must be able to move away";
  EXPECT_GE(fine_distance(r.candidates[static_cast<std::size_t>(r.chosen)], close.position), 1.0 - 0.15);
  EXPECT_FALSE(r.scores[static_cast<std::size_t>(plan_all_feasible(start).chosen)].feasible);  // not straight ahead

  // A peer 20 m away whose planned path crosses ours: only a peer of lower id has the right of way.
  onboard::PeerState crossing;
  crossing.position = Eigen::Vector3d(20, 0, 1);
  for (int k = 0; k <= 12; ++k) crossing.path.push_back(Eigen::Vector3d(3.0, -3.0 + 0.5 * k, 1.0));
  for (std::uint32_t self : {0u, 2u}) {
    cfg.self_id = self;
    crossing.id = 1;
    planner::PlanResult p = plan_all_feasible(start);
    const auto rep = onboard::coordinate(p, start, std::vector{crossing}, cfg, 3.0);
    if (self == 0)
      EXPECT_EQ(rep.excluded, 0u);  // robot 0 goes first
    else
      EXPECT_GT(rep.excluded, 0u);  // robot 2 yields to robot 1's path
  }
}

TEST(Coordination, EndpointsNearAPeersGoalArePenalisedByTheLinearRule) {
  const planner::State start = planner::State::hover(Eigen::Vector3d(0, 0, 1), 0.0);
  planner::PlanResult r = plan_all_feasible(start);
  const planner::PlanResult ref = plan_all_feasible(start);
  const planner::Candidate& straight = r.candidates[static_cast<std::size_t>(r.chosen)];
  onboard::PeerState peer;
  peer.id = 1;
  peer.position = Eigen::Vector3d(0, 50, 1);  // far: no separation or position penalty
  peer.goal = straight.primitive.derivative(0, straight.primitive.duration_s()).head<3>();
  onboard::CoordinationConfig cfg;
  onboard::coordinate(r, start, std::vector{peer}, cfg, 3.0);
  for (std::size_t i = 0; i < r.candidates.size(); ++i) {
    const Eigen::Vector3d end = r.candidates[i].primitive.derivative(0, r.candidates[i].primitive.duration_s()).head<3>();
    const double expected = cfg.spread_penalty_nats * std::max(0.0, 1.0 - (end - *peer.goal).norm() / cfg.spread_radius_m);
    EXPECT_NEAR(ref.scores[i].objective - r.scores[i].objective, expected, 1e-9) << i;
  }
  EXPECT_NE(r.chosen, ref.chosen);
  onboard::CoordinationConfig bad;
  bad.separation_m = -1.0;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

TEST(OnboardMerge, PeersKeyframesEnterTheMapAndTheLocalGridOnceEach) {
  const Outbox& o = cave_outbox();
  rt::Runtime runtime(test::cpu_options(2));
  onboard::Onboard robot(runtime, o.onboard, o.home);
  LocalGrid reference(o.onboard.grid, o.onboard.sensor, o.home);
  const ReconstructionOptions ro = onboard::reconstruction_options(o.onboard);
  for (const auto& m : o.messages) {
    Keyframe kf = decode_keyframe(m.bytes);
    kf.id = team::team_keyframe_id(7, kf.id);
    insert_keyframe(runtime, kf, reference, ro);
    EXPECT_TRUE(robot.merge_keyframe(kf));
    EXPECT_FALSE(robot.merge_keyframe(kf));  // idempotent
  }
  EXPECT_EQ(robot.gmm_map().size(), o.messages.size());
  EXPECT_EQ(robot.keyframes_merged(), o.messages.size());
  // The local grid saw them as the robot's own keyframes are inserted: the same cells.
  EXPECT_TRUE(std::equal(robot.local_grid().log_odds().begin(), robot.local_grid().log_odds().end(),
                         reference.log_odds().begin()));
  EXPECT_TRUE(std::equal(robot.local_grid().observed().begin(), robot.local_grid().observed().end(),
                         reference.observed().begin()));
  EXPECT_GT(std::count(reference.observed().begin(), reference.observed().end(), std::uint8_t{1}), 1000);
  // The keyframe policy sees them: no own keyframe where the peer made one.
  EXPECT_FALSE(robot.gmm_map().is_new_keyframe(decode_keyframe(o.messages[0].bytes).T_W_S));

  onboard::OnboardConfig og = o.onboard;
  og.mode = onboard::MapMode::Og;
  onboard::Onboard og_robot(runtime, og, o.home);
  EXPECT_THROW(og_robot.merge_keyframe(decode_keyframe(o.messages[0].bytes)), std::invalid_argument);
}

TEST(OnboardMerge, PeersKeyframesBeyondTheLocalGridEnterTheFrontierMemory) {
  // A robot 25 m from where the peer mapped: its local grid (20 m wide) cannot hold the peer's
  // keyframes, but its frontier memory must know that space, so that it does not fly there.
  const Outbox& o = cave_outbox();
  rt::Runtime runtime(test::cpu_options(2));
  const Eigen::Vector3d away = o.home + Eigen::Vector3d(25.0, 0.0, 0.0);
  onboard::Onboard robot(runtime, o.onboard, away);
  onboard::OnboardConfig off = o.onboard;
  off.planner.global_frontiers.mode = planner::GlobalFrontierMode::Off;
  onboard::Onboard paper(runtime, off, away);
  for (const auto& m : o.messages) {
    Keyframe kf = decode_keyframe(m.bytes);
    kf.id = team::team_keyframe_id(7, kf.id);
    EXPECT_TRUE(robot.merge_keyframe(kf));
    EXPECT_TRUE(paper.merge_keyframe(kf));
  }
  EXPECT_EQ(std::count(robot.local_grid().observed().begin(), robot.local_grid().observed().end(), std::uint8_t{1}), 0);
  const planner::FrontierMemory& memory = robot.planner().frontier_memory();
  ASSERT_TRUE(memory.initialised());
  EXPECT_FALSE(paper.planner().frontier_memory().initialised());  // memory off: nothing folded
  // Every keyframe's sensor origin lies in space its free mixture saw: a passable coarse cell.
  for (const auto& m : o.messages) {
    const Eigen::Vector3f origin = decode_keyframe(m.bytes).T_W_S.translation().cast<float>();
    const std::uint8_t st = memory.state_at(memory.spec().cell_of(origin));
    EXPECT_TRUE(st == planner::FrontierMemory::kFree || st == planner::FrontierMemory::kMixed)
        << "origin " << origin.transpose() << " state " << int(st);
  }
  // Exactly what folding, keyframe by keyframe, the reconstruction of its reach from the keyframes
  // merged so far gives; every known coarse cell within reach of some keyframe.
  GmmMap peer_map(o.onboard.map, o.onboard.sensor);
  const ReconstructionOptions ro = onboard::reconstruction_options(o.onboard);
  const Eigen::Vector3f reach = Eigen::Vector3f::Constant(o.onboard.sensor.r_max() + o.onboard.grid.resolution_m);
  planner::FrontierMemory folded(memory.config());  // the planner's margins
  std::vector<Eigen::Vector3f> origins;
  for (const auto& m : o.messages) {
    Keyframe kf = decode_keyframe(m.bytes);
    kf.id = team::team_keyframe_id(7, kf.id);  // the resampling's counters follow the id
    const Eigen::Vector3f origin = kf.T_W_S.translation().cast<float>();
    origins.push_back(origin);
    peer_map.add(std::move(kf));
    LocalGrid seen = LocalGrid::covering(Box{origin - reach, origin + reach}, o.onboard.grid, o.onboard.sensor);
    reconstruct_region(runtime, peer_map, seen, ro);
    folded.update(seen.view(), o.onboard.bounds);
  }
  std::size_t known = 0;
  const float coarse = memory.spec().resolution_m;
  for (int z = 0; z < memory.spec().dims.z(); ++z)
    for (int y = 0; y < memory.spec().dims.y(); ++y)
      for (int x = 0; x < memory.spec().dims.x(); ++x) {
        const std::uint8_t a = memory.state_at({x, y, z});
        ASSERT_EQ(a, folded.state_at({x, y, z})) << x << " " << y << " " << z;
        if (a == planner::FrontierMemory::kUnknown) continue;
        ++known;
        const Eigen::Vector3f c = memory.spec().center_of(x, y, z);
        bool near = false;
        for (const auto& origin : origins) near = near || ((c - origin).cwiseAbs().array() <= reach.array() + coarse).all();
        ASSERT_TRUE(near) << "known cell " << c.transpose() << " beyond every keyframe's reach";
      }
  EXPECT_GT(known, 2000u);
  EXPECT_EQ(memory.frontier_count(), folded.frontier_count());
}

TEST(ExplorerHooks, EveryOutboxMessageAndTickReachTheHooksAndATickCanEndTheRun) {
  const sim::World world = sim::load_world("cave", 1);
  rt::Runtime runtime(test::cpu_options(2));
  explore::ExplorerConfig config;
  config.duration_s = 20.0;
  config.after_complete = explore::AfterComplete::Continue;
  explore::Explorer explorer(runtime, world, world.starts.front(), config);
  std::size_t messages = 0, ticks = 0;
  std::uint64_t bytes = 0;
  double last_t = -1.0;
  explore::ExplorerHooks hooks;
  hooks.message = [&](const onboard::OutboxMessage& m) {
    ++messages;
    bytes += m.bytes.size();
  };
  hooks.tick = [&](double t, const planner::State&, onboard::Onboard&) {
    ++ticks;
    last_t = t;
    return t < 4.95;  // end the run at t = 5 s
  };
  explorer.set_hooks(hooks);
  const RunSummary s = explorer.run();
  EXPECT_EQ(ticks, 51u);  // t = 0, 0.1, ..., 5.0
  EXPECT_NEAR(last_t, 5.0, 1e-9);
  EXPECT_NEAR(s.duration_s, 5.0, 1e-9);
  EXPECT_EQ(messages, explorer.gmm_map().size());
  EXPECT_EQ(bytes, explorer.ledger().total_bytes("mcg"));
}

}  // namespace
}  // namespace gmmx
