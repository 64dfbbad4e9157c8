#include "pipeline/mapping/fit_scan.h"

#include <algorithm>
#include <stdexcept>

#include "pipeline/mapping/gmm_ops.h"
#include "runtime/timer.h"

namespace gmmx::mapping {
namespace {

double weighted_ll(const std::vector<WindowSummary>& ws) {
  double s = 0.0;
  std::size_t n = 0;
  for (const auto& w : ws) {
    s += w.mean_log_likelihood * static_cast<double>(w.points);
    n += w.points;
  }
  return n ? s / static_cast<double>(n) : 0.0;
}

}  // namespace

double FitResult::occupied_mean_log_likelihood() const { return weighted_ll(occupied_windows); }
double FitResult::free_mean_log_likelihood() const { return weighted_ll(free_windows); }

int FitResult::max_iterations() const {
  int m = 0;
  for (const auto& w : occupied_windows) m = std::max(m, w.iterations);
  for (const auto& w : free_windows) m = std::max(m, w.iterations);
  return m;
}

Keyframe FitResult::keyframe(const Frame& frame, std::uint64_t id) const {
  Keyframe k;
  k.id = id;
  k.t = frame.t;
  k.T_W_S = frame.T_W_S;
  k.occupied = occupied;
  k.free = free;
  return k;
}

FitResult fit_scan(rt::Runtime& runtime, const Frame& frame, const SensorModel& sensor, const MappingConfig& config) {
  rt::ScopedTimer total(nullptr, "fit.total");  // fit_split records fit.total
  rt::ScopedTimer t_split(&runtime.profiler(), "fit.split");
  // The split's blocks run in parallel inside the thread budget.
  const SplitScan split = runtime.threads().run([&] { return split_scan(frame, sensor, config); });  // validates the config
  const double split_s = t_split.stop();
  FitResult out = fit_split(runtime, split, frame.T_W_S, config);
  out.times.split_s = split_s;
  out.times.total_s = total.stop();
  return out;
}

FitResult fit_split(rt::Runtime& runtime, const SplitScan& split, const Pose& T_W_S, const MappingConfig& config) {
  rt::Profiler* prof = &runtime.profiler();
  rt::ScopedTimer total(prof, "fit.total");
  if (config.windows < 1) throw std::invalid_argument("MappingConfig.windows must be >= 1");
  if (config.components < 1) throw std::invalid_argument("MappingConfig.components must be >= 1");
  FitResult out;
  out.dropped_non_finite = split.dropped_non_finite;
  out.dropped_zero_range = split.dropped_zero_range;

  // Occupied windows 0..W-1 and free windows W..2W-1 in one batch: one launch per iteration.
  rt::ScopedTimer t_win(prof, "fit.windows");
  const std::size_t W = static_cast<std::size_t>(config.windows);
  const Points* parts[] = {&split.occupied, &split.free};
  const WindowedPoints all = runtime.threads().run([&] { return azimuth_windows(parts, config.windows); });
  out.times.windows_s = t_win.stop();

  rt::ScopedTimer t_em(prof, "fit.em_all");
  const auto fits = fit_windows(runtime, all, config.components, config.em);
  out.times.em_s = t_em.stop();

  rt::ScopedTimer t_merge(prof, "fit.merge");
  std::vector<Gmm> occ_parts, free_parts;
  for (std::size_t w = 0; w < 2 * W; ++w) {
    const auto& f = fits[w];
    WindowSummary s{f.points, static_cast<int>(f.gmm.size()), f.iterations, f.converged, f.mean_log_likelihood};
    (w < W ? out.occupied_windows : out.free_windows).push_back(s);
    (w < W ? occ_parts : free_parts).push_back(to_gmm(f.gmm, f.points));
  }
  // Eqs. (5)-(6), then sensor -> world with T_W_S.
  out.occupied = transform(merge(occ_parts), T_W_S);
  out.free = transform(merge(free_parts), T_W_S);
  out.times.merge_s = t_merge.stop();
  out.times.total_s = total.stop();
  return out;
}

}  // namespace gmmx::mapping
