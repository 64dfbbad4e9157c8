#pragma once
// The robot's software (../shared/DESIGN.md, "Data flow of one sensor tick", onboard side): one
// object that takes sensor frames and the vehicle state, keeps the map and the local grid, returns
// the next motion primitive when asked, and puts every message the robot transmits into an outbox.
// It knows nothing of meshes, ray casters, ground truth, metrics or files: a simulator, a recorded
// bag, a ROS topic or a team member drive it the same way.
//
// Per frame (insert): the scan is split once (Sec. IV-A, Fig. 3) into occupied/free points in the
// sensor frame (for EM) and world-frame rays that follow the same split (for the grids); then
//  - MCG (the paper's method): the local grid is recentred and its novel boxes are rebuilt from the
//    GMM submap (Sec. IV-B, Fig. 4); a scan whose origin lies in no keyframe box becomes a keyframe
//    (windowed EM, Eqs. (5)-(6)), is inserted into the local grid by resampling and ray tracing,
//    added to the GMM map and encoded into the outbox; other scans reach the grid as configured
//    (non_keyframes);
//  - OG (the Section VI baseline): raw rays go into a global sparse log-odds grid and the local
//    grid; each scan's changeset is encoded into the outbox.
// On request (plan): Algorithm 1 on the local grid from the given vehicle state.
//
// Completion: exploration is complete once the global frontier memory reaches no live frontier from
// the vehicle for `complete_after_rounds` planning rounds in a row (every frontier it knows of was
// cleared or given up). Then, with return_home, the planner's frontier field is replaced by the
// geodesic distance to the home position and the information reward is switched off, so the vehicle
// flies back.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "pipeline/map/gmm_map.h"
#include "pipeline/map/link.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/og_map.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/map/scan_rays.h"
#include "pipeline/mapping/mapping_config.h"
#include "pipeline/mapping/scan_split.h"
#include "pipeline/onboard/coordination.h"
#include "pipeline/planner/planner.h"
#include "pipeline/sensor_model.h"
#include "pipeline/types.h"
#include "runtime/runtime.h"

namespace gmmx::onboard {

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
NonKeyframeInsert parse_non_keyframes(const std::string& text);  ///< raw|fit|skip; throws std::invalid_argument
std::string to_string(NonKeyframeInsert n);

struct OnboardConfig {
  MapMode mode = MapMode::Mcg;
  /// Seed of the EM initialisation and of the GMM resampling (Random123 counters).
  std::uint64_t seed = 1;
  SensorModel sensor;                 ///< r_max 5 m (Sec. VI), OctoMap's inverse sensor model: every grid's
  mapping::MappingConfig mapping;     ///< W = 10, M = 10 (Sec. VI)
  GmmMapConfig map;                   ///< keyframe box hx = hy = 2 m, hz = 1 m; submap radius 2 r_max
  LocalGridConfig grid;               ///< 20 x 20 x 12 m at 0.2 m (Sec. VI)
  planner::PlannerConfig planner;     ///< Table I primitives, CSQMI + alpha V
  NonKeyframeInsert non_keyframes = NonKeyframeInsert::Raw;
  /// Samples drawn per component when the local grid is rebuilt from GMMs, relative to its support
  /// (1: as many samples as the scan had points, as the paper's reconstruction N = N_o + N_f).
  double resample_ratio = 1.0;
  /// Log-odds of the cells rebuilt from GMMs: Clamped (the map's classification at the sensor
  /// model's clamps, as cells mapped scan after scan read) or Observation (one sensor-model update,
  /// the literal Sec. IV-B). With Observation, space mapped and left reads as informative as
  /// unknown space to CSQMI when it re-enters the local grid (docs/map.md).
  ReconstructionCertainty reconstruction = ReconstructionCertainty::Clamped;
  /// Rays of a reconstruction mark free space only up to the surfaces the grid and the map's
  /// occupied samples hold (ReconstructionOptions::free_rays_stop). Off by default: it removes most
  /// frontiers inside the rock but can leave a narrow passage unflyable (docs/map.md).
  bool free_rays_stop = false;
  /// Exploration bounds (the geofence): frontiers lie inside, and with planner.keep_inside_bounds so
  /// do the paths. Must be finite and non-empty.
  Box bounds;
  /// Completion rule: this many planning rounds in a row without a reachable frontier in the global
  /// memory. 3 (3 s at 1 Hz): a frontier that one fold removes and the next restores is not an end.
  int complete_after_rounds = 3;

  /// Throws std::invalid_argument naming the offending field.
  void validate(const std::string& path = "OnboardConfig") const;
};

/// The resampling options every reconstruction of the module uses (seed, sample ratio, certainty).
ReconstructionOptions reconstruction_options(const OnboardConfig& config);

/// One message the robot transmits: a keyframe (MCG) or a changeset (OG), encoded (pipeline/map/link.h).
struct OutboxMessage {
  link::MessageKind kind = link::MessageKind::Keyframe;
  double t = 0.0;            ///< time of the frame it comes from
  std::uint64_t id = 0;      ///< keyframe id (MCG) or frame sequence (OG)
  std::vector<std::uint8_t> bytes;
};

/// A frame split once: the inputs of both the GMM fit and the ray tracing.
struct PreparedScan {
  double t = 0.0;
  Pose T_W_S = Pose::Identity();
  std::uint64_t sequence = 0;
  mapping::SplitScan split;  ///< sensor frame, for EM
  ScanRays rays;             ///< world frame, the same split, for the grids
};

/// What insert() did with a frame.
struct InsertReport {
  bool keyframe = false;        ///< MCG: the frame became keyframe `keyframe_id`
  std::uint64_t keyframe_id = 0;
  std::size_t rays = 0;
  std::size_t dropped = 0;      ///< non-finite or zero-range entries of the frame
};

class Onboard {
 public:
  /// `home`: where the vehicle starts (the grid is centred there; return_home flies back to it).
  /// Throws std::invalid_argument on an invalid config or a non-finite home.
  Onboard(rt::Runtime& runtime, OnboardConfig config, const Eigen::Vector3d& home);
  ~Onboard();
  Onboard(const Onboard&) = delete;
  Onboard& operator=(const Onboard&) = delete;

  /// Marks the local-grid cells whose centres lie within radius_m of p as free (one miss update): the
  /// launch zone a vehicle is known to start in (see ExplorerConfig::start_free_radius_m).
  void declare_free(const Eigen::Vector3d& p, double radius_m);

  /// Splits a frame once (thread-safe; does not touch the map). Throws std::invalid_argument on a
  /// non-finite pose.
  PreparedScan prepare(const Frame& frame) const;
  /// Updates map, local grid and outbox with a prepared frame (frames in time order).
  InsertReport insert(const PreparedScan& scan);
  InsertReport insert(const Frame& frame) { return insert(prepare(frame)); }

  /// One planning round from `state` on the local grid (or on a snapshot of it, for a planner that
  /// runs beside the mapping; one plan at a time). Updates the completion state.
  planner::PlanResult plan(const planner::State& state);
  planner::PlanResult plan(const GridView& grid, const planner::State& state);

  /// Messages produced since the last call, oldest first.
  std::vector<OutboxMessage> take_outbox();

  /// Team (docs/team.md): a keyframe of a peer's map enters the GMM map (where the keyframe policy
  /// and later reconstructions see it), the planner's frontier memory (its reach reconstructed
  /// from the map on a grid of its own and folded in, wherever it lies) and, when it can reach the local grid, the grid (by
  /// resampling and ray tracing, as the robot's own keyframes). Its id must differ from the robot's
  /// own (0, 1, 2, ...; pipeline/team gives peers' keyframes ids from 2^40 on). Returns false, and
  /// changes nothing, for an id merged before. Throws std::invalid_argument in OG mode.
  bool merge_keyframe(Keyframe keyframe);
  std::size_t keyframes_merged() const { return merged_ids_.size(); }
  /// Peers' latest reported states: each plan() is then coordinated with them (coordination.h).
  void set_peers(std::vector<PeerState> peers, const CoordinationConfig& config);
  const CoordinationReport& last_coordination() const { return last_coordination_; }

  /// No reachable frontier for complete_after_rounds rounds (see the file comment).
  bool exploration_complete() const { return complete_; }
  /// Switches the planner to flying home (after completion, or whenever the mission says so).
  void return_home(bool on);
  bool returning_home() const { return returning_; }
  const Eigen::Vector3d& home() const { return home_; }

  const OnboardConfig& config() const { return cfg_; }
  const GmmMap& gmm_map() const { return map_; }
  const OgMap& og_map() const { return og_; }
  const LocalGrid& local_grid() const { return local_; }
  const planner::Planner& planner() const { return planner_; }
  std::uint64_t keyframes_sent() const { return next_keyframe_id_; }
  /// The local-grid cells that the last insert() traced from the frame's raw rays (every ray, cut at
  /// r_max), in lattice keys; nullopt when that insert did not trace them (a keyframe or a fitted
  /// scan goes in as GMM samples, a skipped one not at all). Valid until the next insert(). Lets an
  /// observer keep its own grid on the same lattice without tracing the scan again.
  std::optional<ScanTraversal> last_raw_traversal() const;

 private:
  void map_mcg(const PreparedScan& scan);
  void map_og(const PreparedScan& scan);

  rt::Runtime& runtime_;
  OnboardConfig cfg_;
  Eigen::Vector3d home_;
  LocalGrid local_;
  GmmMap map_;
  OgMap og_;
  planner::Planner planner_;
  std::vector<OutboxMessage> outbox_;
  std::uint64_t next_keyframe_id_ = 0;
  std::set<std::uint64_t> merged_ids_;
  std::vector<PeerState> peers_;
  CoordinationConfig coordination_;
  CoordinationReport last_coordination_;
  int rounds_without_frontier_ = 0;
  bool complete_ = false;
  bool returning_ = false;
  bool raw_traced_ = false;  // the last insert() traced the frame's raw rays into the local grid
};

}  // namespace gmmx::onboard
