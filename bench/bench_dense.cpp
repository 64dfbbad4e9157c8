// Dense sensors (docs/recorded.md, "Dense scans"): one 128-beam scan (an OS1-128-like LiDAR, 128
// beams over +-22.5 deg x 1024 azimuths = 131,072 beams) from the cave's first start, mapped the way
// `gmmx map` maps it: the split (Sec. IV-A), the fit (windows + EM + merge; and on every point of
// the windows as its baseline), split and fit together, the onboard module's whole insert of a
// keyframe scan and its insert of a scan that is no keyframe, and OctoMap's insertPointCloud of the same returns at the same resolution and
// range, in the same run. Also the paper's VLP-16 scan for scale.
#include <benchmark/benchmark.h>

#include <octomap/octomap.h>

#include <algorithm>
#include <memory>
#include <string>

#include "pipeline/io/input_limits.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/scan_split.h"
#include "pipeline/onboard/onboard.h"
#include "pipeline/sim/lidar.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/world.h"

namespace gmmx {
namespace {

/// One simulated scan per sensor; r_max 5 m (the paper's) and 10 m (a denser share of returns
/// inside the mapping range).
struct Scan {
  Frame frame;
  std::string label;
};

const Scan& scan(int beams) {
  static std::unique_ptr<Scan> s128, s16;
  auto& s = beams == 128 ? s128 : s16;
  if (!s) {
    static const sim::World world = sim::load_world("cave", 1);
    static const sim::RayCaster caster(world.mesh);
    sim::LidarConfig c;
    if (beams == 128) {
      c.beams = 128;
      c.elevation_min_deg = -22.5;
      c.elevation_max_deg = 22.5;
      c.azimuth_samples = 1024;
    }
    const sim::Lidar lidar(c);
    s = std::make_unique<Scan>();
    s->frame = lidar.scan(caster, world.starts.front().pose(), 0.0, 0);
    s->label = std::to_string(beams) + " beams, " + std::to_string(s->frame.points.cols()) + " returns";
  }
  return *s;
}

rt::RuntimeOptions cpu(int threads) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  o.threads = threads;
  o.quiet = true;
  return o;
}

SensorModel sensor(double r_max) {
  SensorModel m;
  m.r_max_m = r_max;
  return m;
}

void label(benchmark::State& state, const Scan& s, double r_max, const rt::Runtime* runtime) {
  state.SetLabel(s.label + ", r_max " + std::to_string(static_cast<int>(r_max)) + " m" +
                 (runtime ? ", " + runtime->describe() : std::string()));
  state.counters["points_per_s"] =
      benchmark::Counter(static_cast<double>(s.frame.points.cols()), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Split(benchmark::State& state, int beams, double r_max) {
  const Scan& s = scan(beams);
  rt::Runtime runtime(cpu(0));
  const mapping::MappingConfig cfg;
  for (auto _ : state) {
    auto split = runtime.threads().run([&] { return mapping::split_scan(s.frame, sensor(r_max), cfg); });
    benchmark::DoNotOptimize(split.occupied.data());
  }
  label(state, s, r_max, &runtime);
}

/// Windows, EM and merge of a split scan (what fit_scan adds to the split), with the default
/// max_points_per_component (dense windows fitted on an evenly spread subset) or, as the baseline, on every
/// point (max_points_per_component 0). Counters: the stages' mean wall times (ms) and EM iterations.
void fit_case(benchmark::State& state, int beams, double r_max, std::size_t max_points_per_component) {
  const Scan& s = scan(beams);
  rt::Runtime runtime(cpu(0));
  mapping::MappingConfig cfg;
  cfg.em.max_points_per_component = max_points_per_component;
  const auto split = runtime.threads().run([&] { return mapping::split_scan(s.frame, sensor(r_max), cfg); });
  double windows_s = 0.0, em_s = 0.0, merge_s = 0.0;
  int max_iterations = 0;
  for (auto _ : state) {
    auto fit = mapping::fit_split(runtime, split, s.frame.T_W_S, cfg);
    windows_s += fit.times.windows_s;
    em_s += fit.times.em_s;
    merge_s += fit.times.merge_s;
    max_iterations = fit.max_iterations();
    benchmark::DoNotOptimize(fit);
  }
  label(state, s, r_max, &runtime);
  const auto n = static_cast<double>(std::max<benchmark::IterationCount>(1, state.iterations()));
  state.counters["windows_ms"] = 1e3 * windows_s / n;
  state.counters["em_ms"] = 1e3 * em_s / n;
  state.counters["merge_ms"] = 1e3 * merge_s / n;
  state.counters["max_iterations"] = max_iterations;
  state.counters["occupied"] = static_cast<double>(split.occupied.cols());
  state.counters["free"] = static_cast<double>(split.free.cols());
}

void BM_Fit(benchmark::State& state, int beams, double r_max) {
  fit_case(state, beams, r_max, mapping::EmConfig{}.max_points_per_component);
}

/// Baseline of BM_Fit: EM on every point of every window.
void BM_FitAllPoints(benchmark::State& state, int beams, double r_max) { fit_case(state, beams, r_max, 0); }

/// Split and fit of the scan with the default settings: the acceptance's "scan fits in 5 ms".
void BM_SplitAndFit(benchmark::State& state, int beams, double r_max) {
  const Scan& s = scan(beams);
  rt::Runtime runtime(cpu(0));
  const mapping::MappingConfig cfg;
  for (auto _ : state) benchmark::DoNotOptimize(mapping::fit_scan(runtime, s.frame, sensor(r_max), cfg));
  label(state, s, r_max, &runtime);
}

/// The onboard module's config for a scan of mapping range r_max, bounded only by the input limits.
onboard::OnboardConfig onboard_config(double r_max) {
  onboard::OnboardConfig cfg;
  cfg.sensor = sensor(r_max);
  const auto lim = static_cast<float>(io::input_limits().max_coordinate_m);
  cfg.bounds = Box{Eigen::Vector3f::Constant(-lim), Eigen::Vector3f::Constant(lim)};
  return cfg;
}

/// The onboard module's whole insert of the scan as a new keyframe (split, fit, local-grid
/// insertion by resampling and ray tracing, encode): a fresh module per iteration, setup untimed.
void BM_OnboardKeyframe(benchmark::State& state, int beams, double r_max) {
  const Scan& s = scan(beams);
  rt::Runtime runtime(cpu(0));
  const onboard::OnboardConfig cfg = onboard_config(r_max);
  for (auto _ : state) {
    state.PauseTiming();
    auto robot = std::make_unique<onboard::Onboard>(runtime, cfg, s.frame.T_W_S.translation());
    state.ResumeTiming();
    benchmark::DoNotOptimize(robot->insert(s.frame));
    state.PauseTiming();
    robot.reset();
    state.ResumeTiming();
  }
  label(state, s, r_max, &runtime);
}

/// The onboard module's insert of the scan when it is no keyframe (its origin lies in a keyframe's
/// box): the raw rays into the local grid, what most scans of a drive cost. The module has mapped
/// the scan once as a keyframe (untimed); each iteration inserts it again at the same pose.
void BM_OnboardScan(benchmark::State& state, int beams, double r_max) {
  const Scan& s = scan(beams);
  rt::Runtime runtime(cpu(0));
  const onboard::OnboardConfig cfg = onboard_config(r_max);
  onboard::Onboard robot(runtime, cfg, s.frame.T_W_S.translation());
  robot.insert(s.frame);
  for (auto _ : state) {
    const auto report = robot.insert(s.frame);
    if (report.keyframe) state.SkipWithError("the repeated scan became a keyframe");
    benchmark::DoNotOptimize(report);
  }
  label(state, s, r_max, &runtime);
}

/// Baseline: OctoMap's insertPointCloud of the same returns (world frame, maxrange r_max: longer
/// rays end free at r_max, as gmmx's split), at the local grid's 0.2 m, into an empty tree.
void BM_OctomapInsert(benchmark::State& state, int beams, double r_max) {
  const Scan& s = scan(beams);
  octomap::Pointcloud cloud;
  const Eigen::Matrix3Xf world = s.frame.T_W_S.cast<float>() * s.frame.points.colwise().homogeneous();
  for (Eigen::Index i = 0; i < world.cols(); ++i) cloud.push_back(world(0, i), world(1, i), world(2, i));
  const Eigen::Vector3d o = s.frame.T_W_S.translation();
  const octomap::point3d origin(static_cast<float>(o.x()), static_cast<float>(o.y()), static_cast<float>(o.z()));
  for (auto _ : state) {
    state.PauseTiming();
    auto tree = std::make_unique<octomap::OcTree>(0.2);
    state.ResumeTiming();
    tree->insertPointCloud(cloud, origin, r_max);
    state.PauseTiming();
    tree.reset();
    state.ResumeTiming();
  }
  label(state, s, r_max, nullptr);
  state.SetLabel(s.label + ", r_max " + std::to_string(static_cast<int>(r_max)) + " m, OctoMap (1 thread)");
}

#define GMMX_DENSE_CASES(beams, rmax)                                                                        \
  BENCHMARK_CAPTURE(BM_Split, b##beams##_r##rmax, beams, rmax)->Unit(benchmark::kMillisecond)->UseRealTime(); \
  BENCHMARK_CAPTURE(BM_Fit, b##beams##_r##rmax, beams, rmax)->Unit(benchmark::kMillisecond)->UseRealTime();   \
  BENCHMARK_CAPTURE(BM_FitAllPoints, b##beams##_r##rmax, beams, rmax)                                         \
      ->Unit(benchmark::kMillisecond)                                                                          \
      ->UseRealTime();                                                                                         \
  BENCHMARK_CAPTURE(BM_SplitAndFit, b##beams##_r##rmax, beams, rmax)                                          \
      ->Unit(benchmark::kMillisecond)                                                                          \
      ->UseRealTime();                                                                                         \
  BENCHMARK_CAPTURE(BM_OnboardKeyframe, b##beams##_r##rmax, beams, rmax)                                      \
      ->Unit(benchmark::kMillisecond)                                                                          \
      ->UseRealTime();                                                                                         \
  BENCHMARK_CAPTURE(BM_OnboardScan, b##beams##_r##rmax, beams, rmax)->Unit(benchmark::kMillisecond)->UseRealTime(); \
  BENCHMARK_CAPTURE(BM_OctomapInsert, b##beams##_r##rmax, beams, rmax)->Unit(benchmark::kMillisecond)->UseRealTime()

GMMX_DENSE_CASES(128, 5);
GMMX_DENSE_CASES(128, 10);
GMMX_DENSE_CASES(16, 5);

}  // namespace
}  // namespace gmmx

BENCHMARK_MAIN();
