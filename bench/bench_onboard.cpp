// The onboard module's per-scan cost and planning step in a small and a large world, same run: its
// cost must follow the map, not the world's box (issue: the robot's software apart from the
// simulator). For each world, a harness run (MCG, 2 threads) records 30 s of frames and planning
// states; each benchmark iteration replays them into a fresh onboard module (setup untimed), timing
// prepare + insert of every frame (split, recenter, reconstruction, fit, local-grid update) and
// plan at every recorded state. Counters: ms per frame and per plan. Worlds: subt-west (40 x 40 x
// 12 m, needs ../shared/data) and the built-in 1 km mine. BM_ExploreStepMode: one whole 1500 s
// step-mode exploration (harness included, as `gmmx explore` runs it; the explorer's set-up and
// ground truth untimed) per world, counter realtime_x = simulated / wall seconds.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/explore/explorer.h"

namespace {

using namespace gmmx;

constexpr double kRecordS = 30.0;

struct Recording {
  std::vector<Frame> frames;
  std::vector<std::size_t> plan_after;  ///< plan k follows frame plan_after[k]
  std::vector<planner::State> states;
  onboard::OnboardConfig config;
  Eigen::Vector3d home = Eigen::Vector3d::Zero();
};

rt::RuntimeOptions options() {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = 2;
  return o;
}

/// One recording per world, made once.
const Recording* recording(const std::string& world_name) {
  static std::map<std::string, std::unique_ptr<Recording>> cache;
  auto it = cache.find(world_name);
  if (it != cache.end()) return it->second.get();
  std::unique_ptr<Recording> rec;
  try {
    const sim::World world = sim::load_world(world_name, 1);
    rt::Runtime runtime(options());
    explore::ExplorerConfig c;
    c.duration_s = kRecordS;
    c.after_complete = explore::AfterComplete::Continue;
    explore::Explorer ex(runtime, world, world.starts.front(), c);
    rec = std::make_unique<Recording>();
    ex.set_observer({[&](const Frame& f) { rec->frames.push_back(f); },
                     [&](const planner::State& s, const planner::PlanResult&) {
                       rec->plan_after.push_back(rec->frames.size() - 1);
                       rec->states.push_back(s);
                     }});
    ex.run();
    rec->config = ex.config().onboard;
    rec->home = world.starts.front().position_m;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_onboard: world %s skipped: %s\n", world_name.c_str(), e.what());
    rec.reset();
  }
  return (cache[world_name] = std::move(rec)).get();
}

void BM_OnboardReplay(benchmark::State& state, const std::string& world_name) {
  const Recording* rec = recording(world_name);
  if (!rec) {
    state.SkipWithError(("world " + world_name + " unavailable").c_str());
    return;
  }
  rt::Runtime runtime(options());
  double frame_s = 0.0, plan_s = 0.0;
  using Clock = std::chrono::steady_clock;
  for (auto _ : state) {
    state.PauseTiming();
    onboard::Onboard robot(runtime, rec->config, rec->home);
    robot.declare_free(rec->home, 0.5);
    state.ResumeTiming();
    std::size_t k = 0;
    for (std::size_t i = 0; i < rec->frames.size(); ++i) {
      const auto t0 = Clock::now();
      robot.insert(rec->frames[i]);
      frame_s += std::chrono::duration<double>(Clock::now() - t0).count();
      for (; k < rec->states.size() && rec->plan_after[k] == i; ++k) {
        const auto p0 = Clock::now();
        benchmark::DoNotOptimize(robot.plan(rec->states[k]));
        plan_s += std::chrono::duration<double>(Clock::now() - p0).count();
      }
    }
    benchmark::DoNotOptimize(robot.take_outbox());
  }
  const auto iters = static_cast<double>(state.iterations());
  state.counters["frame_ms"] = 1e3 * frame_s / (iters * static_cast<double>(rec->frames.size()));
  state.counters["plan_ms"] = 1e3 * plan_s / (iters * static_cast<double>(rec->states.size()));
  state.SetLabel(world_name + ", " + std::to_string(rec->frames.size()) + " frames, " +
                 std::to_string(rec->states.size()) + " plans");
}

void BM_ExploreStepMode(benchmark::State& state, const std::string& world_name) {
  constexpr double kDurationS = 1500.0;
  std::unique_ptr<sim::World> world;
  try {
    world = std::make_unique<sim::World>(sim::load_world(world_name, 1));
  } catch (const std::exception& e) {
    state.SkipWithError(("world " + world_name + " unavailable: " + e.what()).c_str());
    return;
  }
  rt::Runtime runtime(options());
  double wall_s = 0.0;
  RunSummary summary;
  for (auto _ : state) {
    state.PauseTiming();
    explore::ExplorerConfig c;
    c.duration_s = kDurationS;
    c.after_complete = explore::AfterComplete::Continue;
    explore::Explorer ex(runtime, *world, world->starts.front(), c);
    state.ResumeTiming();
    summary = ex.run();
    wall_s += summary.wall_s;
  }
  state.counters["realtime_x"] = kDurationS * static_cast<double>(state.iterations()) / wall_s;
  state.counters["collisions"] = static_cast<double>(summary.collisions);
  state.SetLabel(world_name + ", " + std::to_string(summary.frames) + " frames, " + std::to_string(summary.plans) + " plans");
}

BENCHMARK_CAPTURE(BM_OnboardReplay, subt_west, std::string("subt-west"))->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_OnboardReplay, mine_1km, std::string("mine"))->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_ExploreStepMode, subt_west, std::string("subt-west"))->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(BM_ExploreStepMode, mine_1km, std::string("mine"))->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
