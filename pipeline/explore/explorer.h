#pragma once
// The closed exploration loop of ../shared/DESIGN.md ("Data flow of one sensor tick"), in MCG mode
// (the paper's Monte Carlo GMM mapping: GMM keyframes are the stored and transmitted map, the local
// grid is rebuilt from them) and OG mode (the occupancy-grid baseline of Section VI: raw rays into a
// global sparse grid whose per-scan changesets are transmitted). Both modes share the simulator, the
// local grid, the planner and the metrics; only the map representation differs.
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
#include "pipeline/map/gmm_map.h"
#include "pipeline/map/link.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/og_map.h"
#include "pipeline/mapping/mapping_config.h"
#include "pipeline/planner/planner.h"
#include "pipeline/sim/lidar.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/world.h"
#include "runtime/runtime.h"

namespace gmmx::explore {

enum class MapMode { Mcg, Og };
MapMode parse_mode(const std::string& text);  ///< "mcg" or "og"; throws std::invalid_argument
std::string to_string(MapMode m);

/// How MCG mode puts a scan that is not a keyframe into the local grid. The paper stores no GMM
/// for such a scan (Sec. IV-B, last paragraph) and leaves its local-grid update open.
enum class NonKeyframeInsert {
  Raw,   ///< its raw rays (default: the scan is onboard anyway; costs one ray trace, no EM)
  Fit,   ///< fit its GMMs (not stored) and insert samples of them, as keyframes are inserted
  Skip,  ///< not inserted: the local grid only ever sees GMM samples
};

struct ExplorerConfig {
  MapMode mode = MapMode::Mcg;
  double duration_s = 300.0;          ///< simulated seconds
  std::uint64_t seed = 1;             ///< LiDAR noise and GMM sampling/initialisation
  sim::LidarConfig lidar;             ///< VLP-16-like, 10 Hz (Sec. VI)
  mapping::MappingConfig mapping;     ///< r_max 5 m, W = 10, M = 10 (Sec. VI)
  GmmMapConfig map;                   ///< keyframe box hx = hy = 2 m, hz = 1 m; submap radius 2 r_max
  LocalGridConfig grid;               ///< 20 x 20 x 12 m at 0.2 m (Sec. VI)
  planner::PlannerConfig planner;     ///< Table I primitives, CSQMI + alpha V
  NonKeyframeInsert non_keyframes = NonKeyframeInsert::Raw;
  /// Samples drawn per component when the local grid is rebuilt from GMMs, relative to its support
  /// (1: as many samples as the scan had points, as the paper's reconstruction N = N_o + N_f).
  double resample_ratio = 1.0;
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

  /// Throws std::invalid_argument naming the offending field.
  void validate() const;
};

/// Progress of a run, reported once per metrics row.
struct Progress {
  double t = 0.0;
  double duration_s = 0.0;
  double entropy_nats = 0.0;
  double explored_m3 = 0.0;
  std::uint64_t bytes_sent = 0;
};

class Explorer {
 public:
  /// Throws std::invalid_argument on an invalid config or a start pose that is out of bounds or
  /// in collision.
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

  double time_s() const;
  const GmmMap& gmm_map() const;
  const OgMap& og_map() const;
  const LocalGrid& local_grid() const;
  const EntropyGrid& entropy_grid() const;
  const Ledger& ledger() const;
  const ExplorerConfig& config() const;
  RunSummary summary() const;

 private:
  struct State;
  std::unique_ptr<State> s_;
};

}  // namespace gmmx::explore
