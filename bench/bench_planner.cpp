// One planning step of Algorithm 1 on a 100 x 100 x 60 local grid (0.2 m, the paper's 20 x 20 x 12 m):
// obstacle EDT, frontiers and their field, 65 primitives with stopping checks, CSQMI at every
// feasible endpoint; per backend, 2 threads. Beside it: the distance transform alone against
// scipy.ndimage.distance_transform_edt on the same mask (timed inside /usr/bin/python3, start-up
// excluded; its process CPU time is reported too), and the CSQMI kernel's beams per second per
// backend; the global frontier memory's round (fold, give-up accounting, distance search) alone on a
// small and a 1 km box, and its distance search in a long explored tunnel whose nearest frontier is
// far, against the dense Dijkstra reference (tests/reference) on the same map, same run. Setup is
// excluded from timing.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Random123/philox.h>

#include "pipeline/planner/planner.h"
#ifdef GMMX_HAVE_REFERENCE
#include "reference/frontier_memory_reference.h"
#endif
#include "runtime/csqmi.h"
#include "runtime/runtime.h"

namespace {

using namespace gmmx;
using namespace gmmx::planner;

/// A cave-like local grid: two crossing tunnels (radius 2.6 m) with boulders, observed within 7 m of
/// the robot at the centre (walls occupied at OctoMap's clamp, free space at its free clamp), the
/// rest unknown.
struct CaveGrid {
  GridSpec spec;
  std::vector<float> log_odds;
  std::vector<std::uint8_t> observed;
  CaveGrid() {
    spec.dims = {100, 100, 60};
    spec.origin_m = {-10.0f, -10.0f, -6.0f};
    spec.resolution_m = 0.2f;
    const std::size_t n = spec.cell_count();
    log_odds.assign(n, 0.0f);
    observed.assign(n, 0);
    r123::Philox4x32 rng;
    std::vector<Eigen::Vector3f> boulders;
    for (unsigned k = 0; k < 12; ++k) {
      const auto u = rng({{k, 0, 0, 0}}, {{2019u, 5u}});
      auto f = [](std::uint32_t v) { return static_cast<float>(v >> 8) / 16777216.0f; };
      const float along = -6.0f + 12.0f * f(u[0]);
      if (std::abs(along) < 1.5f) continue;
      boulders.push_back((u[1] & 1u) ? Eigen::Vector3f(along, -1.5f + 3.0f * f(u[2]), -1.5f + 3.0f * f(u[3]))
                                     : Eigen::Vector3f(-1.5f + 3.0f * f(u[2]), along, -1.5f + 3.0f * f(u[3])));
    }
    for (int z = 0; z < spec.dims.z(); ++z)
      for (int y = 0; y < spec.dims.y(); ++y)
        for (int x = 0; x < spec.dims.x(); ++x) {
          const Eigen::Vector3f p = spec.center_of(x, y, z);
          if (p.norm() > 7.0f) continue;  // not yet observed
          const float r_tunnel = std::min(std::hypot(p.y(), p.z()), std::hypot(p.x(), p.z()));
          bool occupied = r_tunnel > 2.6f;
          for (const auto& b : boulders) occupied = occupied || (p - b).norm() < 0.5f;
          if (r_tunnel > 3.0f) continue;  // rock behind the wall is never seen
          const std::size_t i = spec.linear(x, y, z);
          observed[i] = 1;
          log_odds[i] = occupied ? 3.511f : -2.0f;
        }
  }
  GridView view() const { return GridView{.spec = spec, .log_odds = log_odds.data(), .observed = observed.data()}; }
  std::vector<std::uint8_t> obstacle_mask() const {
    std::vector<std::uint8_t> m(spec.cell_count());
    for (std::size_t i = 0; i < m.size(); ++i) m[i] = view().classify(i) != CellClass::Free;
    return m;
  }
};

const CaveGrid& cave() {
  static const CaveGrid g;
  return g;
}

std::unique_ptr<rt::Runtime> make_runtime(bool opencl, benchmark::State& state, int threads = 2) {
  rt::RuntimeOptions o;
  o.backend = opencl ? rt::BackendChoice::OpenCL : rt::BackendChoice::Cpu;
  o.threads = threads;
  o.quiet = true;
  auto r = std::make_unique<rt::Runtime>(o);
  if (opencl && r->backend() != rt::BackendKind::OpenCL) {
    state.SkipWithError(("no OpenCL device: " + r->fallback_reason()).c_str());
    return nullptr;
  }
  return r;
}

/// One planning round; `memory` selects the global frontier memory (Off: the paper's planner). The
/// memory's give-up and stall rules are switched off: over the repeated rounds at the same start they
/// would give up frontier after frontier, so the work per round would depend on the iteration count.
/// Each round does what every round of a run does (fold, walls, frontier set, Dijkstra).
/// `bounds_half_m` > 0: exploration bounds of +-bounds_half_m horizontally (+-20 m vertically) instead of
/// the grid's box.
void BM_PlanningStep(benchmark::State& state, bool opencl, FrontierMetric metric, int threads,
                     GlobalFrontierMode memory = GlobalFrontierMode::Always, float bounds_half_m = 0.0f) {
  auto runtime = make_runtime(opencl, state, threads);
  if (!runtime) return;
  PlannerConfig cfg;
  cfg.frontier_metric = metric;
  cfg.global_frontiers.mode = memory;
  cfg.global_frontiers.give_up_rounds = 60000;
  cfg.global_frontiers.stall_rounds = std::numeric_limits<int>::max();
  Planner planner(*runtime, cfg);
  const CaveGrid& g = cave();
  const Box bounds = bounds_half_m > 0.0f ? Box{{-bounds_half_m, -bounds_half_m, -20.0f}, {bounds_half_m, bounds_half_m, 20.0f}}
                                          : Box{g.spec.origin_m, g.spec.max_corner()};
  const State start = State::hover({0.0, 0.0, 0.0}, 0.3);
  PlanResult r = planner.plan(g.view(), bounds, start);  // warm-up: OpenCL program build
  for (auto _ : state) {
    r = planner.plan(g.view(), bounds, start);
    benchmark::DoNotOptimize(r.chosen);
  }
  int feasible = 0;
  for (const auto& s : r.scores) feasible += s.feasible;
  state.counters["feasible"] = feasible;
  state.counters["frontier_cells"] = static_cast<double>(r.frontier_cells);
  state.counters["plans_per_s"] = benchmark::Counter(1.0, benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(runtime->describe());
}

/// One round of the global frontier memory as the planner runs it (fold, note_position, distance_at
/// from 66 points around the vehicle), the cave grid moving 0.2 m along x per round over 4 m and
/// back, so that every fold changes cells; bounds of +-bounds_half_m horizontally, +-20 m vertically
/// (coarse cells aligned with the grid as in the small box). The per-round cost depends on the local
/// grid and the map, not on the box.
void BM_FrontierMemoryRound(benchmark::State& state, float bounds_half_m) {
  FrontierMemoryConfig cfg;
  cfg.give_up_rounds = 60000;  // no give-ups: the same work every round (see BM_PlanningStep)
  cfg.stall_rounds = std::numeric_limits<int>::max();
  FrontierMemory memory(cfg);
  const CaveGrid& g = cave();
  const Box bounds{{-bounds_half_m, -bounds_half_m, -20.0f}, {bounds_half_m, bounds_half_m, 20.0f}};
  std::vector<Eigen::Vector3f> queries;
  for (int k = 0; k < 66; ++k)
    queries.emplace_back(2.0f * std::cos(0.0952f * static_cast<float>(k)), 2.0f * std::sin(0.0952f * static_cast<float>(k)), 0.0f);
  auto round = [&](int k) {
    GridView v = g.view();
    const float dx = 0.2f * static_cast<float>(k % 40 < 20 ? k % 40 : 40 - k % 40);
    v.spec.origin_m.x() += dx;
    memory.update(v, bounds);
    memory.note_position({dx, 0.0f, 0.0f});
    std::vector<Eigen::Vector3f> q = queries;
    for (auto& p : q) p.x() += dx;
    return memory.distance_at(q);
  };
  for (int k = 0; k < 40; ++k) round(k);  // the map of every position
  int k = 0;
  for (auto _ : state) {
    const std::vector<float> d = round(k++);
    benchmark::DoNotOptimize(d.data());
  }
  state.counters["blocks"] = static_cast<double>(memory.block_count());
  state.counters["memory_MiB"] = static_cast<double>(memory.memory_bytes()) / (1024.0 * 1024.0);
  state.counters["frontiers"] = static_cast<double>(memory.frontier_count());
  state.counters["region_cells"] = static_cast<double>(memory.spec().cell_count());
}

void BM_DistanceTransform(benchmark::State& state, int threads) {
  const auto mask = cave().obstacle_mask();
  std::vector<float> out(mask.size());
  const rt::ThreadBudget budget(threads);
  for (auto _ : state) {
    squared_distance_transform(mask.data(), cave().spec.dims, out.data(), budget);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["voxels_per_s"] =
      benchmark::Counter(static_cast<double>(mask.size()), benchmark::Counter::kIsIterationInvariantRate);
}

/// scipy.ndimage.distance_transform_edt on the identical mask; each iteration's time is measured
/// inside Python (time.perf_counter around the call), so interpreter start-up is excluded.
void BM_DistanceTransform_Scipy(benchmark::State& state) {
  const auto mask = cave().obstacle_mask();
  const std::string dir = std::filesystem::temp_directory_path() / "gmmx_bench_planner";
  std::filesystem::create_directories(dir);
  {
    std::ofstream f(dir + "/mask.bin", std::ios::binary);
    f.write(reinterpret_cast<const char*>(mask.data()), static_cast<std::streamsize>(mask.size()));
  }
  {
    std::ofstream f(dir + "/edt.py");
    f << "import sys, time, numpy as np, scipy.ndimage as nd\n"
         "m = np.fromfile('" << dir << "/mask.bin', dtype=np.uint8).reshape(60, 100, 100) == 0\n"
         "nd.distance_transform_edt(m)\n"
         "for _ in range(int(sys.argv[1])):\n"
         "    t = time.perf_counter(); c = time.process_time(); nd.distance_transform_edt(m)\n"
         "    print(time.perf_counter() - t, time.process_time() - c)\n";
  }
  const int reps = 5;
  FILE* p = popen(("/usr/bin/python3 " + dir + "/edt.py " + std::to_string(reps * 4)).c_str(), "r");
  if (!p) {
    state.SkipWithError("cannot run /usr/bin/python3");
    return;
  }
  std::vector<double> times;
  double t = 0.0, c = 0.0, cpu_total = 0.0;
  while (std::fscanf(p, "%lf %lf", &t, &c) == 2) {
    times.push_back(t);
    cpu_total += c;
  }
  if (pclose(p) != 0 || times.empty()) {
    state.SkipWithError("scipy is unavailable");
    return;
  }
  std::size_t k = 0;
  for (auto _ : state) state.SetIterationTime(times[k++ % times.size()]);
  // Python's process CPU time per call: comparable with the single-thread case's CPU column when
  // the machine is shared (wall times then include waiting for a core).
  state.counters["scipy_cpu_ms"] = 1e3 * cpu_total / static_cast<double>(times.size());
  state.counters["voxels_per_s"] =
      benchmark::Counter(static_cast<double>(mask.size()), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Csqmi(benchmark::State& state, bool opencl) {
  auto runtime = make_runtime(opencl, state);
  if (!runtime) return;
  const CaveGrid& g = cave();
  // The endpoints of the 65 candidates from the centre.
  const auto cands = build_action_space(State::hover({0.0, 0.0, 0.0}, 0.3), {});
  std::vector<float> endpoints;
  for (const auto& c : cands) {
    const Eigen::Vector4d e = c.primitive.derivative(0, c.primitive.duration_s());
    for (int a = 0; a < 4; ++a) endpoints.push_back(static_cast<float>(e[a]));
  }
  const PlannerConfig cfg;
  const auto beams = rt::lidar_beam_subset(cfg.beam_elevations, cfg.beam_azimuths, static_cast<float>(cfg.beam_half_fov_rad));
  const std::size_t cells = g.spec.cell_count();
  const rt::CsqmiGrid cg{g.spec, {g.log_odds.data(), cells}, {g.observed.data(), cells}};
  const rt::CsqmiParams params = cfg.csqmi_params(SensorModel{});
  std::vector<double> info(cands.size());
  rt::csqmi(*runtime, cg, params, endpoints, beams, info);  // warm-up
  for (auto _ : state) {
    rt::csqmi(*runtime, cg, params, endpoints, beams, info);
    benchmark::DoNotOptimize(info.data());
  }
  state.counters["beams_per_s"] = benchmark::Counter(static_cast<double>(cands.size() * beams.size() / 3),
                                                     benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(runtime->describe());
}


/// A 400 m tunnel along x (3 x 3 m) with side galleries every 20 m, observed by local grids folded
/// every 5 m along it: the galleries run 11.5 m off in +y and their ends are left unobserved
/// (frontiers), except those within 40 m of the vehicle at x = 200 m, 6 m dead ends seen whole. The
/// nearest frontier is then ~40 m away while frontiers lie all along the map: a Dijkstra from every
/// frontier settles most of the tunnel, the A* search the part between the vehicle and it.
struct TunnelMap {
  static constexpr float kLength = 400.0f, kVehicleX = 200.0f;
  static bool in_gallery(const Eigen::Vector3f& p, bool open_only) {
    for (float g = 10.0f; g < kLength; g += 20.0f) {
      if (open_only && std::abs(g - kVehicleX) < 40.0f) continue;
      if (std::abs(p.x() - g) < 1.5f && p.y() >= 0.0f && p.y() < (std::abs(g - kVehicleX) < 40.0f ? 6.0f : 11.5f) &&
          std::abs(p.z()) < 1.5f)
        return true;
    }
    return false;
  }
  /// The local grid (20 x 20 x 12 m at 0.2 m) centred at (cx, 0, 0): free inside the tunnel and
  /// galleries, occupied in the 0.4 m of rock around them, observed within 7 m of the centre;
  /// the far ends of the open galleries (y > 10 m) stay unobserved.
  static void local(float cx, GridSpec& spec, std::vector<float>& lo, std::vector<std::uint8_t>& obs) {
    spec.dims = {100, 100, 60};
    spec.origin_m = {cx - 10.0f, -10.0f, -6.0f};
    spec.resolution_m = 0.2f;
    lo.assign(spec.cell_count(), 0.0f);
    obs.assign(spec.cell_count(), 0);
    for (int z = 0; z < spec.dims.z(); ++z)
      for (int y = 0; y < spec.dims.y(); ++y)
        for (int x = 0; x < spec.dims.x(); ++x) {
          const Eigen::Vector3f p = spec.center_of(x, y, z);
          if ((p - Eigen::Vector3f(cx, 0.0f, 0.0f)).norm() > 7.0f || p.x() < 0.0f || p.x() > kLength) continue;
          if (p.y() > 10.0f && in_gallery(p, true)) continue;  // beyond what was seen: a frontier
          auto open = [&](const Eigen::Vector3f& q) {
            return (std::abs(q.y()) < 1.5f && std::abs(q.z()) < 1.5f) || in_gallery(q, false);
          };
          bool near = open(p);
          const bool inside = near;
          for (int k = 0; k < 6 && !near; ++k) {
            Eigen::Vector3f q = p;
            q[k / 2] += (k % 2 ? 0.4f : -0.4f);
            near = open(q);
          }
          if (!near) continue;  // rock behind the wall is never seen
          const std::size_t i = spec.linear(x, y, z);
          obs[i] = 1;
          lo[i] = inside ? -2.0f : 3.511f;
        }
  }
};

template <class Memory>
void BM_FrontierMemoryFarFrontier(benchmark::State& state) {
  FrontierMemoryConfig cfg;
  cfg.give_up_rounds = 60000;
  cfg.stall_rounds = std::numeric_limits<int>::max();
  Memory memory(cfg);
  const Box bounds{{-8.0f, -8.0f, -6.0f}, {TunnelMap::kLength + 8.0f, 20.0f, 6.0f}};
  GridSpec spec;
  std::vector<float> lo;
  std::vector<std::uint8_t> obs;
  for (float cx = 0.0f; cx <= TunnelMap::kLength; cx += 5.0f) {
    TunnelMap::local(cx, spec, lo, obs);
    GridView v;
    v.spec = spec;
    v.log_odds = lo.data();
    v.observed = obs.data();
    memory.update(v, bounds);
  }
  std::vector<Eigen::Vector3f> queries{{TunnelMap::kVehicleX, 0.0f, 0.0f}};
  for (int k = 0; k < 65; ++k)
    queries.emplace_back(TunnelMap::kVehicleX + 1.0f * std::cos(0.0967f * static_cast<float>(k)),
                         1.0f * std::sin(0.0967f * static_cast<float>(k)), 0.0f);
  std::vector<float> d;
  for (auto _ : state) {
    d = memory.distance_at(queries);
    benchmark::DoNotOptimize(d.data());
  }
  state.counters["frontiers"] = static_cast<double>(memory.frontier_count());
  state.counters["distance_m"] = d.empty() ? 0.0 : static_cast<double>(d[0]);
}

// The 1-thread case's CPU column is the whole step's CPU cost (with 2 threads it only shows the
// calling thread's share), the figure to use when the machine is shared.
BENCHMARK_CAPTURE(BM_PlanningStep, cpu, false, FrontierMetric::Euclidean, 2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanningStep, cpu_1thread, false, FrontierMetric::Euclidean, 1)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanningStep, cpu_no_memory, false, FrontierMetric::Euclidean, 2, GlobalFrontierMode::Off)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanningStep, cpu_no_memory_1thread, false, FrontierMetric::Euclidean, 1, GlobalFrontierMode::Off)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanningStep, cpu_bounds_1km, false, FrontierMetric::Euclidean, 2, GlobalFrontierMode::Always, 500.0f)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_FrontierMemoryRound, box_32m, 16.0f)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_FrontierMemoryRound, box_1km, 500.0f)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_FrontierMemoryFarFrontier, FrontierMemory)->Name("FrontierMemoryFarFrontier/astar")->UseRealTime()->Unit(benchmark::kMillisecond);
#ifdef GMMX_HAVE_REFERENCE
BENCHMARK_TEMPLATE(BM_FrontierMemoryFarFrontier, reference::DenseFrontierMemory)
    ->Name("FrontierMemoryFarFrontier/dense_dijkstra_reference")
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);
#endif
BENCHMARK_CAPTURE(BM_PlanningStep, opencl, true, FrontierMetric::Euclidean, 2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PlanningStep, cpu_geodesic, false, FrontierMetric::Geodesic, 2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_DistanceTransform, threads1, 1)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_DistanceTransform, threads2, 2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DistanceTransform_Scipy)->UseManualTime()->Iterations(20)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Csqmi, cpu, false)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Csqmi, opencl, true)->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
