// Simulated LiDAR: one VLP-16-like scan (16 x 1800 = 28.8k rays) from a start pose of the built-in
// cave, of the 1 km procedural mine and of the SubT cave (skipped if ../shared/data is absent). The baseline is plain single-ray
// Embree (rtcIntersect1) on one thread in scan order; beside it, on identical rays, the
// rtcIntersect16 packets (rays grouped into 16-azimuth tiles of one ring, Lidar::trace_order) and
// both spread over 2 threads of the budget, and the full scan as the simulator runs it (packets,
// 2 threads, plus noise and frame assembly). Setup (mesh, BVH) is excluded from timing. Also the
// world set-up itself, the procedural cave as the baseline of the procedural mine: generating the
// mesh, and building the Embree scene (BVH) over it.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/sim/lidar.h"
#include "pipeline/sim/procedural_cave.h"
#include "pipeline/sim/procedural_mine.h"
#include "pipeline/sim/world.h"

namespace {

using namespace gmmx;

struct Scene {
  sim::World world;
  std::unique_ptr<sim::RayCaster> caster;
};

/// Loads a world once per process; nullptr if its data is absent.
const Scene* scene(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Scene>> cache;
  auto it = cache.find(name);
  if (it != cache.end()) return it->second.get();
  std::unique_ptr<Scene> s;
  if (name == "subt") {
    const std::string p = std::string(GMMX_SHARED_DATA_DIR) + "/subt-cave/cave_world.obj";
    if (std::filesystem::exists(p)) {
      setenv("GMMX_DATA_DIR", GMMX_SHARED_DATA_DIR, 0);
      s = std::make_unique<Scene>();
      s->world = sim::load_world("subt");
    }
  } else {
    s = std::make_unique<Scene>();
    s->world = sim::load_world(name, 1);
  }
  if (s) s->caster = std::make_unique<sim::RayCaster>(s->world.mesh);
  return cache.emplace(name, std::move(s)).first->second.get();
}

/// scene(name), or nullptr after marking the benchmark skipped.
const Scene* scene_or_skip(benchmark::State& state, const std::string& name) {
  const Scene* s = scene(name);
  if (!s) state.SkipWithError(("../shared/data for world '" + name + "' is absent; skipping").c_str());
  return s;
}

/// `tiled`: trace in the lidar's trace order (16-azimuth tiles of one ring) instead of scan order.
void BM_Cast(benchmark::State& state, const std::string& world, sim::TraceMode mode, int threads, bool tiled) {
  const Scene* s = scene_or_skip(state, world);
  if (!s) return;
  const sim::Lidar lidar;
  const Pose T_W_S = s->world.starts.at(0).pose();
  const Eigen::Matrix3Xf dirs_W = T_W_S.linear().cast<float>() * lidar.directions();
  const Eigen::Vector3f o = T_W_S.translation().cast<float>();
  std::vector<float> out(static_cast<std::size_t>(dirs_W.cols()));
  const rt::ThreadBudget budget(threads);
  for (auto _ : state) {
    s->caster->intersect(o, dirs_W, 0.0f, lidar.config().max_range_m, out.data(), threads > 1 ? &budget : nullptr, mode,
                          tiled ? lidar.trace_order().data() : nullptr);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  std::size_t hits = 0;
  for (float r : out) hits += r != sim::RayCaster::kNoHit;
  state.counters["rays/s"] = benchmark::Counter(static_cast<double>(state.iterations()) * static_cast<double>(out.size()),
                                                benchmark::Counter::kIsRate);
  state.counters["rays"] = static_cast<double>(out.size());
  state.counters["hits"] = static_cast<double>(hits);
}

void BM_Scan(benchmark::State& state, const std::string& world, int threads) {
  const Scene* s = scene_or_skip(state, world);
  if (!s) return;
  const sim::Lidar lidar;
  const Pose T_W_S = s->world.starts.at(0).pose();
  const rt::ThreadBudget budget(threads);
  std::uint64_t seq = 0;
  for (auto _ : state) {
    Frame f = lidar.scan(*s->caster, T_W_S, 0.0, seq++, threads > 1 ? &budget : nullptr);
    benchmark::DoNotOptimize(f.points.data());
  }
  state.counters["rays/s"] = benchmark::Counter(static_cast<double>(state.iterations()) * lidar.config().rays(),
                                                benchmark::Counter::kIsRate);
}

/// Mesh generation of a procedural world from seed 1 ("cave" or "mine"), start poses included.
void BM_Generate(benchmark::State& state, const std::string& world) {
  std::size_t triangles = 0;
  for (auto _ : state) {
    const sim::TriangleMesh m = world == "mine" ? sim::generate_mine().mesh : sim::generate_cave().mesh;
    triangles = m.num_triangles();
    benchmark::DoNotOptimize(m.vertices.data());
  }
  state.counters["triangles"] = static_cast<double>(triangles);
}

/// The Embree scene (BVH) over a world's mesh, as the simulator builds it once per run.
void BM_SceneBuild(benchmark::State& state, const std::string& world) {
  const Scene* s = scene(world);
  for (auto _ : state) {
    const sim::RayCaster caster(s->world.mesh);
    benchmark::DoNotOptimize(&caster);
  }
  state.counters["triangles/s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * static_cast<double>(s->world.mesh.num_triangles()), benchmark::Counter::kIsRate);
}

using sim::TraceMode;
BENCHMARK_CAPTURE(BM_Cast, cave_single_1thread_baseline, "cave", TraceMode::Single, 1, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Cast, cave_packet16_1thread, "cave", TraceMode::Packet16, 1, true)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Cast, cave_single_2threads, "cave", TraceMode::Single, 2, false)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Cast, cave_packet16_2threads, "cave", TraceMode::Packet16, 2, true)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Scan, cave_full_scan_2threads, "cave", 2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Cast, mine_single_1thread_baseline, "mine", TraceMode::Single, 1, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Cast, mine_packet16_1thread, "mine", TraceMode::Packet16, 1, true)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Cast, mine_packet16_2threads, "mine", TraceMode::Packet16, 2, true)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Scan, mine_full_scan_2threads, "mine", 2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Generate, cave_baseline, "cave")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Generate, mine, "mine")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_SceneBuild, cave_baseline, "cave")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_SceneBuild, mine, "mine")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Cast, subt_single_1thread_baseline, "subt", TraceMode::Single, 1, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Cast, subt_packet16_1thread, "subt", TraceMode::Packet16, 1, true)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Cast, subt_single_2threads, "subt", TraceMode::Single, 2, false)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Cast, subt_packet16_2threads, "subt", TraceMode::Packet16, 2, true)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Scan, subt_full_scan_2threads, "subt", 2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
