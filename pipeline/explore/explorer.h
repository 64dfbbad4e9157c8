#pragma once
// The simulation harness around the onboard module (../shared/DESIGN.md, "Data flow of one sensor
// tick"): a world mesh, the simulated LiDAR, the vehicle following the chosen primitives, the
// clearance check, the evaluation's entropy grid, the link ledger and the recorder. The robot's
// software itself (pipeline/onboard/onboard.h: mapping in MCG or OG mode, local grid, planner,
// outbox) is driven only through its interface: frames in, plans and messages out.
//
// Step mode (run()): simulated time advances one sensor period per tick and each stage runs to
// completion before the next, so the same seed gives the same trajectory whatever the thread count.
// Real-time mode (run_realtime()): see its comment.

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "pipeline/explore/run_recorder.h"
#include "pipeline/map/entropy_grid.h"
#include "pipeline/map/link.h"
#include "pipeline/map/link_novelty.h"
#include "pipeline/map/link_rate.h"
#include "pipeline/map/link_stream.h"
#include "pipeline/onboard/onboard.h"
#include "pipeline/sim/lidar.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/world.h"
#include "runtime/runtime.h"

namespace gmmx::explore {

using onboard::MapMode;
using onboard::NonKeyframeInsert;
using onboard::parse_mode;
using onboard::to_string;

/// What a run does once the onboard module reports the exploration complete.
enum class AfterComplete {
  Stop,      ///< end the run (default: the mission is done)
  Return,    ///< fly back to the start through known space, then end
  Continue,  ///< keep exploring until duration_s (for campaigns of fixed length)
};
AfterComplete parse_after_complete(const std::string& text);  ///< stop|return|continue
std::string to_string(AfterComplete a);

struct ExplorerConfig {
  /// The robot's software: mapping mode, sensor model, mapping, map, local grid, planner (its
  /// bounds and seed are set by the harness: from `bounds` and `seed` below).
  onboard::OnboardConfig onboard;
  double duration_s = 300.0;          ///< simulated seconds
  std::uint64_t seed = 1;             ///< LiDAR noise and the onboard module's seed (GMM sampling/initialisation)
  sim::LidarConfig lidar;             ///< VLP-16-like, 10 Hz (Sec. VI)
  /// Exploration bounds (a geofence: frontiers inside, paths inside when the planner keeps to
  /// them), coverage and entropy are measured over them. nullopt: the world's bounds.
  std::optional<Box> bounds;
  double metrics_period_s = 1.0;      ///< metrics.csv rows (>= 1 Hz)
  /// The vehicle is in collision when the mesh is closer than this to its centre: a ~0.5 m wide
  /// quadrotor's half span. The planner keeps planner.collision_radius_m (larger) from occupied
  /// and unknown cells.
  double vehicle_radius_m = 0.25;
  /// The launch zone: cells of the local grid within this radius of the start (or within the start's
  /// clearance to the world, if that is smaller) are marked free at t = 0. The vehicle starts in free
  /// space, and a LiDAR with a +-15 deg vertical field of view cannot see the cells right above and
  /// below itself: the vertical band it sees at distance d is +-0.27 d, so with the planner's safety
  /// volume (0.42 m vertical requirement, margins included) nothing closer than about 1.6 m ahead is
  /// known well enough to fly through until the vehicle has moved. 2 m covers that band.
  double start_free_radius_m = 2.0;
  /// Stop early once the planner has found no feasible action this many rounds in a row with the
  /// vehicle at rest (exploration is over or the vehicle is boxed in). 0: never.
  int stop_after_stuck_rounds = 30;
  AfterComplete after_complete = AfterComplete::Stop;
  /// Return: the run ends once the vehicle is within this distance of the start, at rest.
  double home_radius_m = 1.0;
  /// Coverage ground truth: the world's free space reachable from the start inside the bounds (a
  /// flood fill at the evaluation resolution, pipeline/sim/reachable.h, cached in
  /// sim::default_cache_dir()), for metrics.csv's coverage and the summary's time to 50/80/90/95/99 %.
  bool reachable_coverage = true;
  /// Index of the world's declared start pose used (recorded in summary.json; -1: a custom pose).
  int start_index = -1;
  /// The link (docs/map.md): keyframes go out in this format (link::kVersion2, quantised and
  /// entropy-coded with link_coding, or link::kVersion: 40 bytes a component); other messages in v1.
  std::uint16_t link_version = link::kVersion2;
  link::KeyframeCoding link_coding;
  /// Components the map sent already explains are dropped before encoding (off by default).
  link::NoveltyConfig link_novelty;
  /// Capacity of the link in bit/s (0: unlimited, every message arrives when sent): the queue of
  /// link_rate.h. The base station's map is built from what arrived.
  double link_rate_bps = 0.0;
  /// At the end of an MCG run, score the base station's map and the onboard map against the world
  /// (link_quality.h; two reconstructions over the bounds) into summary.json's link.quality.
  bool link_quality = false;

  /// Throws std::invalid_argument naming the offending field.
  void validate(const std::string& path = "ExplorerConfig") const;
};

/// Parses "xmin,ymin,zmin,xmax,ymax,zmax" (metres); throws std::invalid_argument when a value is
/// missing or not finite, or the box is inverted or empty.
Box parse_bounds(const std::string& text);

/// Progress of a run, reported once per metrics row.
struct Progress {
  double t = 0.0;
  double duration_s = 0.0;
  double entropy_nats = 0.0;
  double explored_m3 = 0.0;
  std::uint64_t bytes_sent = 0;
};

/// Callbacks for recording what the harness feeds the onboard module and gets back (tests, replays).
struct ExplorerObserver {
  std::function<void(const Frame&)> frame;  ///< each simulated frame, before the onboard module sees it
  /// each adopted planning round: the state it planned from and its result
  std::function<void(const planner::State&, const planner::PlanResult&)> plan;
};

/// One message on the link, for link.csv: when it was sent and arrived, its kind, version and size.
struct LinkRecord {
  double sent_t = 0.0;
  double delivered_t = -1.0;  ///< -1: still queued at the end of the run
  link::MessageKind kind = link::MessageKind::Keyframe;
  std::uint16_t version = link::kVersion;
  std::uint64_t id = 0;
  std::uint64_t bytes = 0;
};

/// Hooks for a transport beside the onboard module (a team member, docs/team.md).
struct ExplorerHooks {
  /// each message of the robot's outbox, after the ledger has counted it (a transport sends it)
  std::function<void(const onboard::OutboxMessage&)> message;
  /// step mode, once per tick after the mapping and before a planning round: the time, the vehicle's
  /// state and the onboard module, for a transport that merges peers' keyframes and sets their
  /// states. Returning false ends the run.
  std::function<bool(double t, const planner::State&, onboard::Onboard&)> tick;
};

class Explorer {
 public:
  /// Throws std::invalid_argument on an invalid config or a start pose that is out of bounds, in
  /// collision, or inside a solid or outside the world (most rays from it cross the mesh an even
  /// number of times: the world's mesh must enclose its free space, as every built-in world's does).
  Explorer(rt::Runtime& runtime, const sim::World& world, const sim::StartPose& start, ExplorerConfig config);
  ~Explorer();
  Explorer(const Explorer&) = delete;
  Explorer& operator=(const Explorer&) = delete;

  /// Step mode: runs to duration_s (or until stuck), writing to recorder if given. Returns the
  /// summary (also written as summary.json).
  RunSummary run(RunRecorder* recorder = nullptr, const std::function<void(const Progress&)>& progress = {});

  /// Real-time mode: simulated time follows the wall clock. Mapping runs at the sensor rate on the
  /// calling thread while planning runs concurrently as a TBB task inside the thread budget, on a
  /// snapshot of the local grid. A frame that arrives while mapping still works on the previous one
  /// is dropped (counted in summary.frames_dropped: the newest scan is worth more than a late one);
  /// a plan that overruns its period delays the next plan, and the vehicle keeps following the
  /// current primitive (whose stopping primitive is safe) meanwhile.
  RunSummary run_realtime(RunRecorder* recorder = nullptr, const std::function<void(const Progress&)>& progress = {});

  /// One sensor tick of step mode (exposed for tests). Returns false once the run is over.
  bool step();
  void set_observer(ExplorerObserver observer);
  /// Called with each message as it arrives at the base station (delivered_t set), in arrival order.
  void set_delivery_observer(std::function<void(const link::QueuedMessage&)> delivered);
  void set_hooks(ExplorerHooks hooks);

  double time_s() const;
  const onboard::Onboard& onboard() const;
  const GmmMap& gmm_map() const;
  const OgMap& og_map() const;
  const LocalGrid& local_grid() const;
  const EntropyGrid& entropy_grid() const;
  /// The exploration bounds in use (config.bounds or the world's).
  const Box& bounds() const;
  const Ledger& ledger() const;
  /// The base station: the map rebuilt from the messages the link delivered.
  const link::BaseStation& base_station() const;
  /// Every message sent, in sending order, with its arrival time.
  const std::vector<LinkRecord>& link_log() const;
  const ExplorerConfig& config() const;
  RunSummary summary() const;

 private:
  struct State;
  std::unique_ptr<State> s_;
};

}  // namespace gmmx::explore
