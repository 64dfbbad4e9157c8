// Closed-loop exploration in small built worlds: the nearest-frontier baseline planner explores
// box-room to completion in both map modes without collision, and the revisit regression of the
// MCG local grid (docs/map.md, "Reconstruction certainty"): in a T whose branch the vehicle explores
// first, one-observation reconstructions draw the CSQMI planner back into the branch when it passes
// the junction again; the clamped reconstruction does not.
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "pipeline/explore/explorer.h"
#include "pipeline/sim/procedural_mine.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

/// A closed T on a 0.5 m lattice: a corridor x in [0, 36], y in [0, 3], z in [0, 2] and a dead-end
/// branch x in [16.5, 19.5], y in [3, 12]; the start at the branch's end, facing the corridor. 2 m
/// high, so that a +-15 deg, 5 m LiDAR at mid height maps floor and ceiling as it passes: nothing
/// in the branch is left to explore once the vehicle has flown out of it.
sim::World t_world() {
  const float cell = 0.5f;
  const std::vector<sim::CellBox> boxes{{{0, 0, 0}, {72, 6, 4}}, {{33, 6, 0}, {39, 24, 4}}};
  sim::World w;
  w.name = "t-junction";
  w.mesh = sim::mesh_cell_union(boxes, {72, 24, 4}, cell, Eigen::Vector3f::Zero()).mesh;
  w.bounds = {Eigen::Vector3f::Zero(), Eigen::Vector3f(36.0f, 12.0f, 2.0f)};
  w.starts = {{"branch-end", {18.0, 10.5, 1.0}, -M_PI / 2}};
  return w;
}

/// The vehicle's position at every adopted planning round (1 Hz), and the run's summary.
struct Track {
  RunSummary summary;
  std::vector<double> t;
  std::vector<Eigen::Vector3d> p;
};

Track run(const sim::World& world, explore::ExplorerConfig config) {
  rt::Runtime runtime(test::cpu_options(2));
  explore::Explorer explorer(runtime, world, world.starts.front(), config);
  Track track;
  explorer.set_observer({nullptr, [&](const planner::State& s, const planner::PlanResult&) {
                           track.t.push_back(explorer.time_s());
                           track.p.push_back(s.position);
                         }});
  track.summary = explorer.run();
  return track;
}

TEST(ExploreWorlds, NearestFrontierExploresBoxRoomToCompletionInBothModes) {
  const sim::World room = sim::load_world("box-room", 1);
  for (const auto mode : {onboard::MapMode::Mcg, onboard::MapMode::Og}) {
    explore::ExplorerConfig config;
    config.onboard.mode = mode;
    config.onboard.planner.objective = planner::PlannerObjective::NearestFrontier;
    config.duration_s = 120.0;
    config.after_complete = explore::AfterComplete::Stop;
    const Track r = run(room, config);
    const std::string what = onboard::to_string(mode);
    EXPECT_EQ(r.summary.planner, "nearest-frontier");
    EXPECT_EQ(r.summary.collisions, 0) << what;
    EXPECT_GE(r.summary.complete_t_s, 0.0) << what << ": not complete in " << config.duration_s << " s";
    EXPECT_GT(r.summary.coverage_end, 0.95) << what;
    EXPECT_GT(r.summary.distance_travelled_m, 3.0) << what << ": it must fly to the frontiers";
  }
}

/// Seconds the vehicle spent inside the branch (y > 4: a metre past the corridor's wall) after it
/// first left it (y < 2.5: in the corridor).
double seconds_back_in_branch(const Track& r) {
  bool left = false;
  double back = 0.0;
  for (std::size_t i = 1; i < r.p.size(); ++i) {
    left = left || r.p[i].y() < 2.5;
    if (left && r.p[i].y() > 4.0) back += r.t[i] - r.t[i - 1];
  }
  return back;
}

TEST(ExploreWorlds, McgDoesNotReenterAnExploredBranchWithClampedReconstructions) {
  const sim::World world = t_world();
  std::vector<double> back;
  // The certainty alone (rays through surfaces, the literal Sec. IV-B), then the onboard default
  // (clamped, rays stopping at surfaces).
  const std::pair<ReconstructionCertainty, bool> cases[] = {
      {ReconstructionCertainty::Observation, false}, {ReconstructionCertainty::Clamped, false},
      {ReconstructionCertainty::Clamped, true}};
  for (const auto& [certainty, stop] : cases) {
    explore::ExplorerConfig config;
    config.onboard.mode = onboard::MapMode::Mcg;
    config.onboard.reconstruction = certainty;
    config.onboard.free_rays_stop = stop;
    // Out of the branch by t = 26 s, to the corridor's east end and back past the junction by 75 s
    // (the branch left the 20 m local grid and re-enters it rebuilt from GMMs).
    config.duration_s = 100.0;
    const Track r = run(world, config);
    EXPECT_EQ(r.summary.collisions, 0);
    bool left = false;
    for (const auto& p : r.p) left = left || p.y() < 2.5;
    ASSERT_TRUE(left) << "the vehicle never left the branch";
    back.push_back(seconds_back_in_branch(r));
  }
  EXPECT_GT(back[0], 5.0) << "observation: the one-observation cells should draw it back (the cause reproduced)";
  EXPECT_LT(back[1], 1.0) << "clamped: it should not re-enter the branch";
  EXPECT_LT(back[2], 1.0) << "clamped, rays stopping at surfaces: it should not re-enter the branch";
}

}  // namespace
}  // namespace gmmx
