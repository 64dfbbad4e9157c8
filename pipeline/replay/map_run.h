#pragma once
// Mapping recorded data (harness side, ../shared/DESIGN.md): the onboard module (pipeline/onboard/)
// with its planner off, fed frame by frame from a Source (a scan folder with a pose file, a ROS
// bag), as `gmmx map` runs it (docs/map.md, "gmmx map"). The run keeps the link ledger, each scan's
// time per stage, and, when the source fails part way (a truncated file, a stamp that goes back),
// the map built so far and the reason it stopped.
//
// Step mode maps every frame. Real-time mode replays at the recording's rate: frame k is due
// t_k - t_0 after the start; a frame that arrives while mapping still works on an earlier one waits,
// and is dropped (counted) when a newer frame arrives before mapping is free, as a robot's latest-
// frame mailbox does. The time spent reading and decoding files is not counted as replay time (a
// sensor delivers its frames without that cost).

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/map/link.h"
#include "pipeline/onboard/onboard.h"
#include "pipeline/sim/source.h"
#include "runtime/runtime.h"

namespace gmmx::replay {

struct MapRunConfig {
  /// The robot's mapping: sensor model, mapping, map and local grid. Its bounds are set by the run
  /// (the planner is off, so they only need to be valid).
  onboard::OnboardConfig onboard;
  bool realtime = false;
  /// Stop after this many frames read (0: all).
  std::size_t max_frames = 0;

  /// Throws std::invalid_argument naming the offending field.
  void validate(const std::string& path = "MapRunConfig") const;
};

/// Per-scan time of one stage over the scans in which it ran (nearest-rank percentiles).
struct StageTiming {
  std::string name;
  std::size_t scans = 0;
  double p50_s = 0.0;
  double p95_s = 0.0;
  double max_s = 0.0;
  double total_s = 0.0;
};

struct MapRunSummary {
  std::string source;
  std::size_t frames_read = 0;     ///< frames the source yielded
  std::size_t scans = 0;           ///< frames mapped
  std::size_t frames_dropped = 0;  ///< real-time mode: frames superseded while mapping was busy
  std::size_t points = 0;          ///< returns of the mapped scans
  std::size_t dropped_points = 0;  ///< non-finite or zero-range entries of the mapped scans
  std::size_t keyframes = 0;
  std::size_t components = 0;
  std::uint64_t bytes_sent = 0;    ///< the link's keyframe messages
  std::uint64_t bytes_raw = 0;     ///< the same scans sent raw
  double t_first_s = 0.0;          ///< source time of the first and last frame read
  double t_last_s = 0.0;
  double wall_s = 0.0;
  double read_s = 0.0;             ///< of wall_s: reading and decoding the source
  /// "scan" (the whole per-scan mapping time) first, then every profiled stage by name.
  std::vector<StageTiming> stages;
  /// Non-empty when the source or the mapping failed: the reason, with the frame it happened at.
  /// Everything mapped before it is kept.
  std::string error;

  nlohmann::json to_json() const;
};

/// Progress after each frame read.
struct MapProgress {
  std::size_t frames_read = 0;
  std::optional<std::size_t> frames_total;  ///< when the source knows its size
  std::size_t keyframes = 0;
  std::uint64_t bytes_sent = 0;
};

class MapRun {
 public:
  /// Throws std::invalid_argument on an invalid config.
  MapRun(rt::Runtime& runtime, MapRunConfig config);
  ~MapRun();
  MapRun(const MapRun&) = delete;
  MapRun& operator=(const MapRun&) = delete;

  /// Maps the source to its end (or max_frames, or its first error: see MapRunSummary::error).
  /// Runs once per MapRun.
  MapRunSummary run(sim::Source& source, const std::function<void(const MapProgress&)>& progress = {});

  /// The onboard module (nullptr until the first frame: it is created at that frame's position).
  const onboard::Onboard* onboard() const { return robot_.get(); }
  /// Keyframes in the order they were sent (empty before the first frame).
  const std::vector<Keyframe>& keyframes() const;
  /// The link: "mcg" keyframe messages and "raw" scans, at source time minus the first frame's.
  const link::Ledger& ledger() const { return ledger_; }
  const MapRunConfig& config() const { return cfg_; }
  /// The per-stage profile of the whole run (one sample per scan and stage).
  const rt::Profiler& profile() const { return total_; }

 private:
  void map_frame(const Frame& frame, MapRunSummary& summary);

  rt::Runtime& runtime_;
  MapRunConfig cfg_;
  std::unique_ptr<onboard::Onboard> robot_;
  link::Ledger ledger_;
  double t0_ = 0.0;
  rt::Profiler total_;
  std::vector<std::vector<double>> stage_samples_;
  std::vector<std::string> stage_names_;
  bool ran_ = false;
};

/// The region a map's reconstruction covers by default: every keyframe's sensor position grown by
/// r_max (all of its occupied and free samples lie within r_max of it) and one cell. Throws
/// std::invalid_argument for an empty map.
Box map_extent(const GmmMap& map, double r_max_m, double resolution_m);

}  // namespace gmmx::replay
