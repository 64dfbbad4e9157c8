#pragma once
// Scoped stage timers and the per-stage profile that `gmmx ... --profile` prints.

#include <chrono>
#include <cstddef>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

namespace gmmx::rt {

/// Nearest-rank percentile (p in [0, 1]) of ascending values; 0 for none.
double nearest_rank(const std::vector<double>& sorted, double p);

/// Thread-safe collection of wall-clock samples per named stage.
class Profiler {
 public:
  struct Stat {
    std::string name;
    std::size_t calls = 0;
    double total_s = 0.0;
    double mean_s = 0.0;
    double p95_s = 0.0;
    double max_s = 0.0;
  };

  void record(std::string_view stage, double seconds);
  /// Stages sorted by name.
  std::vector<Stat> stats() const;
  /// A fixed-width table: stage, calls, mean ms, p95 ms, total ms, share of the summed totals.
  std::string table() const;
  void reset();

 private:
  mutable std::mutex mutex_;
  std::map<std::string, std::vector<double>, std::less<>> samples_;
};

/// Measures from construction to destruction (or stop()) and records into a profiler (may be null).
class ScopedTimer {
 public:
  ScopedTimer(Profiler* profiler, std::string_view stage);
  ~ScopedTimer();
  ScopedTimer(const ScopedTimer&) = delete;
  ScopedTimer& operator=(const ScopedTimer&) = delete;

  /// Seconds since construction.
  double elapsed_s() const;
  /// Records now and returns the seconds recorded; the destructor then records nothing.
  double stop();

 private:
  Profiler* profiler_;
  std::string stage_;
  std::chrono::steady_clock::time_point start_;
  bool stopped_ = false;
};

}  // namespace gmmx::rt
