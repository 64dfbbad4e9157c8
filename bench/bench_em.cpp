// Windowed EM (Section IV-A): the em_step kernel per backend, the whole scan fit, the same EM work
// through Armadillo's gmm_full, and the windowless 100-component fit of the paper's comparison.
//
// Input: the built-in synthetic VLP-16-like scan (16 beams x 1800 azimuths = 28,800 beams), split
// at r_max = 5 m into occupied and free points, W = 10 windows x M = 10 components each.
#include <armadillo>
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/mapping/em_fit.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/scan_split.h"
#include "pipeline/mapping/synthetic_scan.h"
#include "runtime/em_step.h"

namespace gmmx {
namespace {

/// The scan's 2 W windows, the k-means++ start of each and the iteration counts of a converged fit.
struct Scene {
  Frame frame;
  mapping::MappingConfig cfg;
  mapping::WindowedPoints windows;  // occupied windows, then free windows
  std::vector<mapping::WindowGmm> init;
  std::vector<int> iterations;
  std::size_t updates_per_fit = 0;  // sum over windows of points * components * iterations
};

const Scene& scene() {
  static const Scene s = [] {
    Scene sc;
    sc.frame = mapping::synthetic_scan();
    const auto split = mapping::split_scan(sc.frame, SensorModel{}, sc.cfg);
    const auto occ = mapping::azimuth_windows(split.occupied, sc.cfg.windows);
    const auto fre = mapping::azimuth_windows(split.free, sc.cfg.windows);
    sc.windows.points.resize(3, occ.points.cols() + fre.points.cols());
    sc.windows.points << occ.points, fre.points;
    sc.windows.offsets = occ.offsets;
    for (std::size_t w = 1; w < fre.offsets.size(); ++w) sc.windows.offsets.push_back(occ.offsets.back() + fre.offsets[w]);
    rt::RuntimeOptions o;
    o.backend = rt::BackendChoice::Cpu;
    rt::Runtime runtime(o);
    const auto fits = mapping::fit_windows(runtime, sc.windows, sc.cfg.components, sc.cfg.em);
    for (const auto& f : fits) {
      sc.init.push_back(f.initial);
      sc.iterations.push_back(f.iterations);
      sc.updates_per_fit += f.points * f.gmm.size() * static_cast<std::size_t>(f.iterations);
    }
    return sc;
  }();
  return s;
}

rt::RuntimeOptions options(bool opencl, int threads) {
  rt::RuntimeOptions o;
  o.backend = opencl ? rt::BackendChoice::OpenCL : rt::BackendChoice::Cpu;
  o.threads = threads;
  o.strict = opencl;
  return o;
}

bool opencl_available() { return !rt::list_opencl_devices().empty(); }

/// One em_step launch over all 20 windows from the initial parameters.
void BM_EmStep(benchmark::State& state, bool opencl, int threads) {
  if (opencl && !opencl_available()) {
    state.SkipWithError("no OpenCL device");
    return;
  }
  const Scene& sc = scene();
  rt::Runtime runtime(options(opencl, threads));
  rt::EmBatch batch;
  const auto& P = sc.windows.points;
  for (Eigen::Index i = 0; i < P.cols(); ++i) {
    batch.x.push_back(P(0, i));
    batch.y.push_back(P(1, i));
    batch.z.push_back(P(2, i));
  }
  std::vector<float> constants;
  std::vector<std::uint32_t> active;
  std::uint32_t co = 0;
  std::size_t updates = 0;
  for (std::size_t w = 0; w < sc.windows.windows(); ++w) {
    const std::size_t a = sc.windows.offsets[w], n = sc.windows.offsets[w + 1] - a;
    rt::EmWindow ew;
    ew.point_offset = static_cast<std::uint32_t>(a);
    ew.point_count = static_cast<std::uint32_t>(n);
    ew.component_offset = co;
    ew.component_count = static_cast<std::uint32_t>(sc.init[w].size());
    const Eigen::Vector3f c = P.middleCols(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(n)).rowwise().mean();
    for (int k = 0; k < 3; ++k) ew.centre[k] = c[k];
    mapping::WindowGmm local = sc.init[w];
    for (auto& m : local.means) m -= c.cast<double>();
    std::vector<float> cw(local.size() * GMMX_EM_CONST_STRIDE);
    mapping::em_constants(local, 1e-6, cw.data());
    constants.insert(constants.end(), cw.begin(), cw.end());
    batch.windows.push_back(ew);
    active.push_back(static_cast<std::uint32_t>(w));
    co += ew.component_count;
    updates += n * local.size();
  }
  rt::EmStatistics stats;
  rt::em_step(runtime, batch, constants, active, stats);  // warm-up: program build, upload
  for (auto _ : state) {
    rt::em_step(runtime, batch, constants, active, stats);
    benchmark::DoNotOptimize(stats.log_likelihood.data());
  }
  state.counters["updates_per_s"] = benchmark::Counter(static_cast<double>(updates), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["updates_per_s_per_thread"] =
      benchmark::Counter(static_cast<double>(updates) / runtime.threads().threads(), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(runtime.describe());
}

/// The whole scan: split, windows, k-means++ initialisation, EM of all windows to convergence, merge.
void BM_FitScan(benchmark::State& state, bool opencl, int threads, int windows, int components) {
  if (opencl && !opencl_available()) {
    state.SkipWithError("no OpenCL device");
    return;
  }
  const Scene& sc = scene();
  rt::Runtime runtime(options(opencl, threads));
  mapping::MappingConfig cfg = sc.cfg;
  cfg.windows = windows;
  cfg.components = components;
  auto r = mapping::fit_scan(runtime, sc.frame, SensorModel{}, cfg);  // warm-up
  for (auto _ : state) {
    r = mapping::fit_scan(runtime, sc.frame, SensorModel{}, cfg);
    benchmark::DoNotOptimize(r.occupied.components.data());
  }
  state.counters["scans_per_s"] = benchmark::Counter(1.0, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["max_iterations"] = r.max_iterations();
  state.SetLabel(runtime.describe() + ", " + std::to_string(windows) + "x" + std::to_string(components));
}

/// The paper's comparison in one measurement: every iteration fits the scan windowless (1 x 100)
/// once and windowed (10 x 10) ten times, interleaved (5 windowed, the windowless, 5 windowed), so
/// both see the same machine load; the counters are the mean time of each and their ratio (the
/// paper: 1.22 s / 0.12 s = 10.2x on a 4-core i7-6500U). On a shared machine this ratio is far
/// steadier than the ratio of two separate benchmarks run a minute apart. ratio_of_min compares
/// the fastest fit of each.
void BM_WindowedVsWindowless(benchmark::State& state, int threads) {
  const Scene& sc = scene();
  rt::Runtime runtime(options(false, threads));
  mapping::MappingConfig windowed = sc.cfg, windowless = sc.cfg;
  windowless.windows = 1;
  windowless.components = windowed.windows * windowed.components;
  auto timed = [&](const mapping::MappingConfig& cfg) {
    const auto t0 = std::chrono::steady_clock::now();
    auto r = mapping::fit_scan(runtime, sc.frame, SensorModel{}, cfg);
    benchmark::DoNotOptimize(r.occupied.components.data());
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  timed(windowed);  // warm-up
  timed(windowless);
  double t_windowed = 0.0, t_windowless = 0.0;
  double min_windowed = std::numeric_limits<double>::infinity(), min_windowless = min_windowed;
  std::int64_t n_windowed = 0, n_windowless = 0;
  auto run_windowed = [&] {
    const double t = timed(windowed);
    t_windowed += t;
    min_windowed = std::min(min_windowed, t);
    ++n_windowed;
  };
  for (auto _ : state) {
    for (int i = 0; i < 5; ++i) run_windowed();
    const double t = timed(windowless);
    t_windowless += t;
    min_windowless = std::min(min_windowless, t);
    ++n_windowless;
    for (int i = 0; i < 5; ++i) run_windowed();
  }
  const double mw = t_windowed / static_cast<double>(n_windowed), ml = t_windowless / static_cast<double>(n_windowless);
  state.counters["windowed_ms"] = mw * 1e3;
  state.counters["windowless_ms"] = ml * 1e3;
  state.counters["ratio"] = ml / mw;
  // Best of each: what either reaches when the machine lets it (robust to other tenants' bursts).
  state.counters["windowed_min_ms"] = min_windowed * 1e3;
  state.counters["windowless_min_ms"] = min_windowless * 1e3;
  state.counters["ratio_of_min"] = min_windowless / min_windowed;
  state.SetLabel(runtime.describe() + ", windowless 1x" + std::to_string(windowless.components) + " / windowed " +
                 std::to_string(windowed.windows) + "x" + std::to_string(windowed.components));
}

/// gmmx's EM alone from the recorded initialisation (the same work Armadillo does below).
void BM_EmFromInit(benchmark::State& state, bool opencl, int threads) {
  if (opencl && !opencl_available()) {
    state.SkipWithError("no OpenCL device");
    return;
  }
  const Scene& sc = scene();
  rt::Runtime runtime(options(opencl, threads));
  auto fits = mapping::fit_windows(runtime, sc.windows, sc.cfg.components, sc.cfg.em, &sc.init);
  for (std::size_t w = 0; w < fits.size(); ++w)
    if (fits[w].iterations != sc.iterations[w]) state.SkipWithError("iteration counts differ from the recorded fit");
  for (auto _ : state) {
    fits = mapping::fit_windows(runtime, sc.windows, sc.cfg.components, sc.cfg.em, &sc.init);
    benchmark::DoNotOptimize(fits.data());
  }
  state.counters["updates_per_s"] =
      benchmark::Counter(static_cast<double>(sc.updates_per_fit), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(runtime.describe());
}

/// Armadillo gmm_full: the same windows, initial parameters (set_params, keep_existing, km_iter 0)
/// and EM iteration count per window; var_floor = reg_covar.
void BM_ArmadilloSameWork(benchmark::State& state) {
  const Scene& sc = scene();
  std::vector<arma::mat> data;
  std::vector<arma::mat> means;
  std::vector<arma::cube> covs;
  std::vector<arma::rowvec> hefts;
  for (std::size_t w = 0; w < sc.windows.windows(); ++w) {
    const std::size_t a = sc.windows.offsets[w], n = sc.windows.offsets[w + 1] - a;
    arma::mat X(3, n);
    for (std::size_t i = 0; i < n; ++i)
      for (int d = 0; d < 3; ++d) X(static_cast<arma::uword>(d), i) = sc.windows.points(d, static_cast<Eigen::Index>(a + i));
    data.push_back(X);
    const auto& g = sc.init[w];
    arma::mat M(3, g.size());
    arma::cube C(3, 3, g.size());
    arma::rowvec H(g.size());
    for (std::size_t k = 0; k < g.size(); ++k) {
      for (int r = 0; r < 3; ++r) {
        M(static_cast<arma::uword>(r), k) = g.means[k][r];
        for (int c = 0; c < 3; ++c) C(static_cast<arma::uword>(r), static_cast<arma::uword>(c), k) = g.covariances[k](r, c);
      }
      H(k) = g.weights[k];
    }
    means.push_back(M);
    covs.push_back(C);
    hefts.push_back(H);
  }
  for (auto _ : state) {
    for (std::size_t w = 0; w < data.size(); ++w) {
      arma::gmm_full model;
      model.set_params(means[w], covs[w], hefts[w]);
      const bool ok = model.learn(data[w], means[w].n_cols, arma::maha_dist, arma::keep_existing, 0,
                                  static_cast<arma::uword>(sc.iterations[w]), sc.cfg.em.reg_covar, false);
      benchmark::DoNotOptimize(ok);
    }
  }
  state.counters["updates_per_s"] =
      benchmark::Counter(static_cast<double>(sc.updates_per_fit), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel("armadillo gmm_full " ARMA_VERSION_NAME);
}

BENCHMARK_CAPTURE(BM_EmStep, cpu_1thread, false, 1)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_EmStep, cpu_budget, false, 0)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_EmStep, opencl, true, 0)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_EmFromInit, cpu_1thread, false, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_EmFromInit, cpu_budget, false, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_EmFromInit, opencl, true, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ArmadilloSameWork)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_FitScan, windowed_cpu_1thread, false, 1, 10, 10)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_FitScan, windowed_cpu_budget, false, 0, 10, 10)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_FitScan, windowed_opencl, true, 0, 10, 10)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_FitScan, windowless_cpu_1thread, false, 1, 1, 100)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_FitScan, windowless_cpu_budget, false, 0, 1, 100)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_FitScan, windowless_opencl, true, 0, 1, 100)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_WindowedVsWindowless, cpu_1thread, 1)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK_CAPTURE(BM_WindowedVsWindowless, cpu_budget, 0)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

}  // namespace
}  // namespace gmmx

BENCHMARK_MAIN();
