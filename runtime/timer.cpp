#include "runtime/timer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace gmmx::rt {

void Profiler::record(std::string_view stage, double seconds) {
  std::lock_guard lock(mutex_);
  auto it = samples_.find(stage);
  if (it == samples_.end()) it = samples_.emplace(std::string(stage), std::vector<double>{}).first;
  it->second.push_back(seconds);
}

double nearest_rank(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0.0;
  const auto rank = static_cast<std::size_t>(std::ceil(p * static_cast<double>(sorted.size())));
  return sorted[std::clamp<std::size_t>(rank, 1, sorted.size()) - 1];
}

std::vector<Profiler::Stat> Profiler::stats() const {
  std::lock_guard lock(mutex_);
  std::vector<Stat> out;
  out.reserve(samples_.size());
  for (const auto& [name, values] : samples_) {
    Stat s;
    s.name = name;
    s.calls = values.size();
    std::vector<double> sorted = values;
    std::sort(sorted.begin(), sorted.end());
    for (double v : sorted) s.total_s += v;
    s.mean_s = s.calls ? s.total_s / static_cast<double>(s.calls) : 0.0;
    s.p95_s = nearest_rank(sorted, 0.95);
    if (!sorted.empty()) s.max_s = sorted.back();
    out.push_back(std::move(s));
  }
  return out;
}

std::string Profiler::table() const {
  const auto all = stats();
  double sum = 0.0;
  std::size_t width = 5;
  for (const auto& s : all) {
    sum += s.total_s;
    width = std::max(width, s.name.size());
  }
  std::string out;
  char line[512];
  std::snprintf(line, sizeof line, "%-*s %8s %11s %11s %12s %7s\n", static_cast<int>(width), "stage", "calls",
                "mean ms", "p95 ms", "total ms", "share");
  out += line;
  for (const auto& s : all) {
    std::snprintf(line, sizeof line, "%-*s %8zu %11.3f %11.3f %12.3f %6.1f%%\n", static_cast<int>(width),
                  s.name.c_str(), s.calls, s.mean_s * 1e3, s.p95_s * 1e3, s.total_s * 1e3,
                  sum > 0.0 ? 100.0 * s.total_s / sum : 0.0);
    out += line;
  }
  return out;
}

void Profiler::reset() {
  std::lock_guard lock(mutex_);
  samples_.clear();
}

ScopedTimer::ScopedTimer(Profiler* profiler, std::string_view stage)
    : profiler_(profiler), stage_(stage), start_(std::chrono::steady_clock::now()) {}

ScopedTimer::~ScopedTimer() {
  if (!stopped_) stop();
}

double ScopedTimer::elapsed_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

double ScopedTimer::stop() {
  const double s = elapsed_s();
  if (!stopped_ && profiler_ != nullptr) profiler_->record(stage_, s);
  stopped_ = true;
  return s;
}

}  // namespace gmmx::rt
