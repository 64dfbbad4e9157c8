#include "pipeline/explore/explorer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <thread>
#include <atomic>
#include <cstdlib>
#include <vector>
#include <mutex>
#include <optional>

#include <tbb/task_group.h>

#include "pipeline/field_check.h"
#include "pipeline/io/input_limits.h"
#include "pipeline/explore/link_quality.h"
#include "pipeline/sim/reachable.h"

#include "runtime/timer.h"

namespace gmmx::explore {

AfterComplete parse_after_complete(const std::string& text) {
  if (text == "stop") return AfterComplete::Stop;
  if (text == "return") return AfterComplete::Return;
  if (text == "continue") return AfterComplete::Continue;
  throw std::invalid_argument("unknown --after-complete '" + text + "' (expected stop, return or continue)");
}

std::string to_string(AfterComplete a) {
  switch (a) {
    case AfterComplete::Stop: return "stop";
    case AfterComplete::Return: return "return";
    case AfterComplete::Continue: return "continue";
  }
  return "stop";
}

Box parse_bounds(const std::string& text) {
  std::vector<double> v;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t comma = std::min(text.find(',', pos), text.size());
    const std::string field = text.substr(pos, comma - pos);
    char* end = nullptr;
    const double x = std::strtod(field.c_str(), &end);
    if (field.empty() || end != field.c_str() + field.size())
      throw std::invalid_argument("--bounds: '" + field + "' is not a number (expected xmin,ymin,zmin,xmax,ymax,zmax)");
    if (!std::isfinite(x) || std::abs(x) > 1e7)
      throw std::invalid_argument("--bounds: '" + field + "' is not a finite coordinate within 1e7 m");
    v.push_back(x);
    pos = comma + 1;
  }
  if (v.size() != 6) throw std::invalid_argument("--bounds: expected 6 numbers xmin,ymin,zmin,xmax,ymax,zmax, got " + std::to_string(v.size()));
  Box b;
  b.min = Eigen::Vector3d(v[0], v[1], v[2]).cast<float>();
  b.max = Eigen::Vector3d(v[3], v[4], v[5]).cast<float>();
  for (int a = 0; a < 3; ++a)
    if (!(b.max[a] > b.min[a]))
      throw std::invalid_argument("--bounds: max must exceed min on every axis (axis " + std::string(1, "xyz"[a]) +
                                  ": " + std::to_string(b.min[a]) + " .. " + std::to_string(b.max[a]) + ")");
  return b;
}

void ExplorerConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  // The harness sets onboard.bounds (from bounds, checked below, or the world's) and onboard.seed
  // before the run; they are checked again then.
  onboard::OnboardConfig o = onboard;
  o.bounds = Box{Eigen::Vector3f::Constant(-1.0f), Eigen::Vector3f::Constant(1.0f)};
  o.validate(f.key("onboard"));
  f.positive("duration_s", duration_s);
  // seed: every value is valid.
  lidar.validate(f.key("lidar"));
  if (bounds) f.box("bounds", *bounds);
  f.positive("metrics_period_s", metrics_period_s);
  f.non_negative("vehicle_radius_m", vehicle_radius_m);
  f.non_negative("start_free_radius_m", start_free_radius_m);
  f.integer("stop_after_stuck_rounds", stop_after_stuck_rounds, 0);  // 0: never
  if (after_complete == AfterComplete::Return && onboard.planner.global_frontiers.mode == planner::GlobalFrontierMode::Off)
    f.fail("after_complete", "return needs the global frontier memory (onboard.planner.global_frontiers.mode is off)");
  f.positive("home_radius_m", home_radius_m);
  f.integer("start_index", start_index, -1);  // -1: a custom pose
  if (link_version != link::kVersion && link_version != link::kVersion2)
    f.fail("link_version", "must be 1 or 2, got " + std::to_string(link_version));
  link_coding.validate(f.key("link_coding"));
  link_novelty.validate(f.key("link_novelty"));
  f.non_negative("link_rate_bps", link_rate_bps);  // 0: unlimited
}

namespace {

/// Distance up to which the clearance to the mesh is measured; farther counts as this far.
constexpr float kClearanceQueryRadiusM = 10.0f;
/// The vehicle counts as at rest (for the stuck test) below this speed.
constexpr double kRestSpeedMps = 0.05;

/// Rays cast from a start pose to tell the world's free space from solids and the outside (odd, so
/// a majority always exists).
constexpr int kStartRays = 25;

/// How many of kStartRays directions (a Fibonacci sphere) cross the mesh an odd number of times
/// from p. A world's mesh encloses its free space (every built-in world is closed), so from a free
/// point a ray leaves through an odd number of surfaces, and from inside a solid (box-room's pillar)
/// or outside the world through an even number (0: it escapes). A majority over many rays is robust
/// to a ray grazing an edge, coincident faces and the few gaps of an unsealed mesh (subt).
int odd_crossing_rays(const sim::RayCaster& caster, const Eigen::Vector3f& p) {
  constexpr float kStepM = 1e-3f;  // past a hit before the next query: thinner walls count once
  constexpr int kMaxCrossings = 10000;
  const double golden_angle = M_PI * (3.0 - std::sqrt(5.0));
  int odd = 0;
  for (int i = 0; i < kStartRays; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / kStartRays;
    const double r = std::sqrt(1.0 - z * z);
    const Eigen::Vector3f dir =
        Eigen::Vector3d(r * std::cos(golden_angle * i), r * std::sin(golden_angle * i), z).cast<float>();
    int crossings = 0;
    for (float t = 0.0f; crossings < kMaxCrossings; ++crossings) {
      const float hit = caster.intersect(p, dir, t);
      if (hit == sim::RayCaster::kNoHit) break;
      t = hit + std::max(kStepM, 1e-6f * hit);
    }
    odd += crossings % 2;
  }
  return odd;
}

Pose pose_of(const planner::State& st) {
  Pose T = Pose::Identity();
  T.translate(st.position);
  T.rotate(Eigen::AngleAxisd(st.yaw, Eigen::Vector3d::UnitZ()));
  return T;
}

/// The configuration the run uses: the harness's seed and bounds given to the onboard module and
/// the LiDAR.
ExplorerConfig normalised(ExplorerConfig c, const sim::World& world) {
  c.validate();
  if (!c.bounds) c.bounds = world.bounds;
  c.onboard.bounds = *c.bounds;
  c.onboard.seed = c.seed;
  c.lidar.seed = c.seed;
  c.onboard.validate();
  return c;
}

EntropyGridConfig entropy_config(const ExplorerConfig& c) {
  EntropyGridConfig e;
  e.bounds = *c.bounds;
  e.resolution_m = c.onboard.grid.resolution_m;
  e.sensor = c.onboard.sensor;
  return e;
}

}  // namespace

struct Explorer::State {
  State(rt::Runtime& rt, const sim::World& w, const sim::StartPose& start, ExplorerConfig c)
      : runtime(rt),
        world(w),
        cfg(normalised(std::move(c), w)),
        caster(w.mesh),
        lidar(cfg.lidar),
        entropy(entropy_config(cfg)),
        robot(rt, cfg.onboard, start.position_m) {
    if (!cfg.bounds->contains(start.position_m.cast<float>()))
      throw std::invalid_argument("start pose '" + start.name + "' lies outside the exploration bounds");
    if (const int odd = odd_crossing_rays(caster, start.position_m.cast<float>()); 2 * odd < kStartRays)
      throw std::invalid_argument("start pose '" + start.name + "' at (" + io::short_number(start.position_m.x()) + ", " +
                                  io::short_number(start.position_m.y()) + ", " + io::short_number(start.position_m.z()) +
                                  ") is inside a solid or outside the world: " + std::to_string(kStartRays - odd) +
                                  " of " + std::to_string(kStartRays) +
                                  " rays from it cross the mesh an even number of times (from the free space the "
                                  "world's mesh encloses, an odd number)");
    const float clearance = caster.closest_distance(start.position_m.cast<float>(), kClearanceQueryRadiusM);
    if (static_cast<double>(clearance) < cfg.onboard.planner.collision_radius_m)
      throw std::invalid_argument("start pose '" + start.name + "' has only " + std::to_string(clearance) +
                                  " m clearance to the world (the planner needs " +
                                  std::to_string(cfg.onboard.planner.collision_radius_m) + " m)");
    robot.declare_free(start.position_m, std::min(cfg.start_free_radius_m, static_cast<double>(clearance)));
    if (cfg.reachable_coverage) measure_reachable(start);
    home = start.position_m;
    trajectory = planner::MotionPrimitive::stopping(planner::State::hover(start.position_m, start.yaw_rad),
                                                    cfg.onboard.planner.primitives.stop_duration_s);
    summary.mode = to_string(cfg.onboard.mode);
    summary.planner = planner::to_string(cfg.onboard.planner.objective);
    summary.world = world.name;
    summary.seed = cfg.seed;
    summary.start = cfg.start_index;
    summary.start_name = start.name;
    summary.entropy_start_nats = entropy.entropy_nats();
    summary.min_clearance_m = kClearanceQueryRadiusM;
    summary.backend = runtime.describe();
    last_position = start.position_m;
    method = to_string(cfg.onboard.mode);
  }

  rt::Runtime& runtime;
  const sim::World& world;
  ExplorerConfig cfg;
  sim::RayCaster caster;
  sim::Lidar lidar;
  EntropyGrid entropy;
  onboard::Onboard robot;
  Ledger ledger;
  link::NoveltyFilter novelty{cfg.link_novelty};
  link::LinkQueue link_queue{cfg.link_rate_bps};
  link::BaseStation station;
  std::vector<LinkRecord> link_log;
  std::vector<double> behind_s;          ///< base-station lag at each metrics sample (link_summary)
  nlohmann::json link_quality;           ///< score_link's result (null until then)
  std::shared_ptr<const CellSet> reachable;
  std::string method;
  Eigen::Vector3d home = Eigen::Vector3d::Zero();

  planner::MotionPrimitive trajectory;
  double trajectory_t0 = 0.0;
  std::uint64_t tick = 0;
  double next_plan_t = 0.0;
  double next_metrics_t = 0.0;
  double t = 0.0;
  double last_metrics_t = -1.0;
  int stuck_rounds = 0;
  MetricsSample last_plan;  ///< the frontier fields of the last planning round
  bool in_collision = false;
  bool done = false;
  Eigen::Vector3d last_position = Eigen::Vector3d::Zero();
  RunSummary summary;
  RunRecorder* recorder = nullptr;
  const std::function<void(const Progress&)>* progress = nullptr;
  ExplorerObserver observer;
  std::function<void(const link::QueuedMessage&)> delivery_observer;
  ExplorerHooks hooks;

  double period_s() const { return 1.0 / cfg.lidar.rate_hz; }

  /// The coverage ground truth (harness side only: the onboard module never sees it).
  void measure_reachable(const sim::StartPose& start) {
    rt::ScopedTimer timer(&runtime.profiler(), "metrics.reachable");
    sim::ReachableQuery q;
    q.start_m = start.position_m.cast<float>();
    q.bounds = *cfg.bounds;
    q.resolution_m = cfg.onboard.grid.resolution_m;
    sim::Reachable r = sim::reachable_cached(runtime, world.mesh, q);
    summary.reachable_m3 = r.volume_m3;
    reachable = std::make_shared<const CellSet>(std::move(r.cells));
    entropy.set_region(reachable);
  }

  /// The evaluation's metrics grid sees every raw scan. When the onboard module traced this one into
  /// its local grid (same lattice) and the traced box holds all of its rays, the metrics grid applies
  /// that traversal instead of tracing the scan a second time (EntropyGrid::apply_traversal);
  /// otherwise (keyframes, a scan reaching past the local grid) it traces the rays itself.
  void update_metrics_grid(const onboard::PreparedScan& scan) {
    rt::ScopedTimer timer(&runtime.profiler(), "metrics.entropy");
    const rt::RayBatch rays = scan.rays.batch();
    const bool same_lattice = (cfg.onboard.grid.lattice_anchor_m.array() == 0.0f).all();  // the metrics grid's keys
    if (const auto traversal = robot.last_raw_traversal(); same_lattice && traversal && traversal_holds(*traversal, rays)) {
      if (entropy.apply_traversal(*traversal)) return;
    }
    entropy.insert_rays(runtime, rays);
  }

  static bool traversal_holds(const ScanTraversal& tr, const rt::RayBatch& rays) {
    if (rays.ray_count() == 0) return true;
    const Box b = ray_bounds(rays);
    // One cell of margin: a ray ending on the box's face must not be clipped by it.
    const Eigen::Vector3f lo = (tr.key0.cast<float>() + Eigen::Vector3f::Ones()) * tr.resolution_m;
    const Eigen::Vector3f hi = ((tr.key0 + tr.dims).cast<float>() - Eigen::Vector3f::Ones()) * tr.resolution_m;
    return (b.min.array() >= lo.array()).all() && (b.max.array() <= hi.array()).all();
  }

  void update_coverage() {
    if (!entropy.region() || entropy.region_cells() == 0) return;
    const double c = entropy.region_known_fraction();
    summary.coverage_end = c;
    for (std::size_t i = 0; i < summary.time_to_coverage_s.size(); ++i)
      if (summary.time_to_coverage_s[i] < 0.0 && c >= RunSummary::kCoverageLevels[i]) summary.time_to_coverage_s[i] = t;
  }

  /// The robot's transmissions since the last tick go on the link in the configured format (the
  /// ledger counts them as sent); what the link delivers by now reaches the base station.
  void send_outbox() {
    for (auto& m : robot.take_outbox()) {
      std::vector<std::uint8_t> bytes = std::move(m.bytes);
      if (m.kind == MessageKind::Keyframe && (cfg.link_version == link::kVersion2 || cfg.link_novelty.max_hellinger > 0.0)) {
        const Keyframe sent = novelty.filter(link::decode_keyframe(bytes));
        bytes = cfg.link_version == link::kVersion2 ? link::encode_keyframe_v2(sent, cfg.link_coding) : link::encode_keyframe(sent);
      }
      ledger.record(method, bytes, m.t);
      if (hooks.message) hooks.message(onboard::OutboxMessage{m.kind, m.t, m.id, bytes});  // what goes on the link
      link_log.push_back({m.t, -1.0, m.kind, link::peek_header(bytes).version, m.id, bytes.size()});
      link_queue.push(m.kind, m.id, m.t, std::move(bytes));
    }
    for (auto& d : link_queue.advance(t)) {
      link_log[d.sequence].delivered_t = d.delivered_t;
      link::Received r;
      r.header = link::peek_header(d.bytes);
      r.message = link::decode(d.bytes);
      r.bytes = std::move(d.bytes);
      station.receive(r);
      if (delivery_observer) {
        d.bytes = std::move(r.bytes);
        delivery_observer(d);
      }
    }
  }

  /// summary.json's "link": format, rate, bytes sent and delivered, keyframe latency (arrival - sending).
  nlohmann::json link_summary() const {
    std::vector<double> latency;
    std::uint64_t delivered = 0, queued = 0;
    for (const auto& r : link_log) {
      if (r.delivered_t < 0.0) {
        queued += r.bytes;
        continue;
      }
      delivered += r.bytes;
      if (r.kind == MessageKind::Keyframe) latency.push_back(r.delivered_t - r.sent_t);
    }
    std::sort(latency.begin(), latency.end());
    auto quantile = [&](double q) {
      return latency.empty() ? -1.0 : latency[static_cast<std::size_t>(std::floor(q * static_cast<double>(latency.size() - 1)))];
    };
    std::vector<double> behind = behind_s;
    std::sort(behind.begin(), behind.end());
    auto behind_quantile = [&](double q) {
      return behind.empty() ? 0.0 : behind[static_cast<std::size_t>(std::floor(q * static_cast<double>(behind.size() - 1)))];
    };
    return {{"keyframe_version", cfg.link_version},
            {"novelty_max_hellinger", cfg.link_novelty.max_hellinger},
            {"novelty_dropped_components", novelty.dropped()},
            {"rate_bps", cfg.link_rate_bps},
            {"bytes_sent", ledger.total_bytes(method)},
            {"bytes_delivered", delivered},
            {"bytes_queued_at_end", queued},
            {"mean_rate_bps", t > 0.0 ? 8.0 * static_cast<double>(ledger.total_bytes(method)) / t : 0.0},
            {"keyframes_delivered", latency.size()},
            {"keyframe_latency_p50_s", quantile(0.5)},
            {"keyframe_latency_p95_s", quantile(0.95)},
            {"keyframe_latency_max_s", latency.empty() ? -1.0 : latency.back()},
            {"base_station_behind_p50_s", behind_quantile(0.5)},
            {"base_station_behind_p95_s", behind_quantile(0.95)},
            {"base_station_behind_max_s", behind.empty() ? 0.0 : behind.back()},
            {"base_station_keyframes", station.map().size()},
            {"base_station_components", station.map().component_count()},
            {"quality", link_quality}};
  }

  /// With cfg.link_quality: the onboard map (what link format v1 delivers) and the base station's
  /// map scored against the world (link_quality.h) into summary.json's link.quality.
  void score_link() {
    if (!cfg.link_quality || robot.gmm_map().empty()) return;
    rt::ScopedTimer timer(&runtime.profiler(), "metrics.link_quality");
    const OccupancyTruth truth =
        occupancy_truth(runtime, world.mesh, *cfg.bounds, home.cast<float>(), cfg.onboard.grid.resolution_m, reachable);
    const GmmMap* maps[] = {&robot.gmm_map(), &station.map()};
    const auto q = map_quality(runtime, truth, maps, cfg.seed);
    link_quality = {{"onboard", to_json(q[0])}, {"base_station", to_json(q[1])}};
  }

  void record_metrics() {
    // How far behind the base station's map is: the time since the oldest keyframe still on the
    // link was sent (0 when every keyframe sent has arrived).
    double behind = 0.0;
    for (const auto& r : link_log)
      if (r.kind == MessageKind::Keyframe && r.delivered_t < 0.0) {
        behind = t - r.sent_t;
        break;
      }
    behind_s.push_back(behind);
    MetricsSample m;
    m.t = t;
    m.entropy_nats = entropy.entropy_nats();
    m.explored_m3 = entropy.explored_volume_m3();
    m.bytes_sent = ledger.total_bytes(method);
    m.bytes_raw = ledger.total_bytes("raw");
    m.keyframes = robot.gmm_map().size();
    m.components = robot.gmm_map().component_count();
    m.frontier_cells = last_plan.frontier_cells;
    m.global_frontier_cells = last_plan.global_frontier_cells;
    m.frontiers_given_up = last_plan.frontiers_given_up;
    m.global_frontier = last_plan.global_frontier;
    m.coverage = summary.coverage_end;
    last_metrics_t = t;
    if (recorder) recorder->metrics(m);
    if (progress && *progress) (*progress)(Progress{t, cfg.duration_s, m.entropy_nats, m.explored_m3, m.bytes_sent});
  }

  /// Adopts a planning round's result from t0 on; `current` is the state it replaces there.
  void adopt(const planner::PlanResult& result, double t0, const planner::State& current) {
    if (observer.plan) observer.plan(current, result);
    if (recorder) {
      PlanSample p;
      p.t = t0;
      p.x = current.position.x();
      p.y = current.position.y();
      p.z = current.position.z();
      p.yaw = current.yaw;
      p.speed_mps = current.velocity.norm();
      p.candidates = static_cast<int>(result.scores.size());
      for (const auto& s : result.scores) p.feasible += s.feasible ? 1 : 0;
      if (result.chosen >= 0) {
        const planner::CandidateScore& c = result.scores[static_cast<std::size_t>(result.chosen)];
        p.chosen_library = c.library_id;
        p.chosen_index = c.index;
        p.v_x = c.action.v_x_mps;
        p.v_z = c.action.v_z_mps;
        p.omega = c.action.omega_radps;
        p.information_nats = c.information_nats;
        p.frontier_reward_m = c.frontier_reward_m;
        p.objective = c.objective;
      }
      p.start_frontier_distance_m = result.start_frontier_distance_m;
      p.global_frontier = result.global_frontier ? 1 : 0;
      recorder->plan(p);
    }
    trajectory = result.trajectory;
    trajectory_t0 = t0;
    ++summary.plans;
    if (result.global_frontier) ++summary.plans_global_frontier;
    last_plan.frontier_cells = result.frontier_cells;
    last_plan.global_frontier_cells = result.global_frontier_cells;
    last_plan.frontiers_given_up = result.frontiers_given_up;
    last_plan.global_frontier = result.global_frontier ? 1 : 0;
    if (result.stopped) {
      ++summary.plans_stopped;
      if (current.velocity.norm() < kRestSpeedMps) ++stuck_rounds;
    } else {
      stuck_rounds = 0;
    }
    after_plan(current);
  }

  /// The mission rules after a planning round: completion, and what follows it.
  void after_plan(const planner::State& current) {
    if (robot.exploration_complete() && summary.complete_t_s < 0.0) {
      summary.complete_t_s = t;
      if (cfg.after_complete == AfterComplete::Stop) done = true;
      if (cfg.after_complete == AfterComplete::Return) robot.return_home(true);
    }
    if (robot.returning_home() && (current.position - home).norm() <= cfg.home_radius_m &&
        current.velocity.norm() < kRestSpeedMps) {
      summary.returned_home = true;
      done = true;
    }
  }

  void plan() {
    rt::ScopedTimer timer(&runtime.profiler(), "plan");
    const planner::State st = trajectory.at(t - trajectory_t0);
    adopt(robot.plan(st), t, st);
  }

  /// What the simulated vehicle senses at one tick: its state on the current trajectory, the
  /// clearance to the world and the LiDAR frame. A function of the trajectory and the tick only, so
  /// it can be computed ahead while the previous tick is mapped.
  struct Sensed {
    planner::State st;
    float clearance = 0.0f;
    Frame frame;
  };
  std::optional<Sensed> prefetched;  ///< step mode: the next tick's sensing, computed ahead

  Sensed sense(std::uint64_t k, double tk) const {
    Sensed s;
    s.st = trajectory.at(tk - trajectory_t0);
    {
      rt::ScopedTimer timer(&runtime.profiler(), "sim.clearance");
      s.clearance = std::min(kClearanceQueryRadiusM,
                             caster.closest_distance(s.st.position.cast<float>(), kClearanceQueryRadiusM));
    }
    rt::ScopedTimer timer(&runtime.profiler(), "sim.lidar");
    s.frame = lidar.scan(caster, pose_of(s.st), tk, k, &runtime.threads());
    return s;
  }

  /// Moves the vehicle to time t, scans, updates the metrics grid and (through the onboard module)
  /// the map and the local grid, and writes the trajectory and (when due) metrics rows.
  void sense_and_map() { map_sensed(sense(tick, t)); }

  void map_sensed(const Sensed& sensed) {
    const planner::State& st = sensed.st;
    const float clearance = sensed.clearance;
    const Frame& frame = sensed.frame;
    summary.min_clearance_m = std::min(summary.min_clearance_m, static_cast<double>(clearance));
    const bool colliding = static_cast<double>(clearance) < cfg.vehicle_radius_m;
    if (colliding && !in_collision) ++summary.collisions;
    in_collision = colliding;
    summary.distance_travelled_m += (st.position - last_position).norm();
    last_position = st.position;

    if (observer.frame) observer.frame(frame);
    const onboard::PreparedScan scan = robot.prepare(frame);
    ledger.record("raw", MessageKind::RawScan, link::raw_scan_message_bytes(static_cast<std::size_t>(frame.points.cols())), t);
    robot.insert(scan);
    update_metrics_grid(scan);
    send_outbox();
    update_coverage();
    ++summary.frames;

    if (recorder)
      recorder->trajectory({t, st.position.x(), st.position.y(), st.position.z(), st.yaw, st.velocity.x(),
                            st.velocity.y(), st.velocity.z(), static_cast<double>(clearance)});
    if (t + 1e-9 >= next_metrics_t) {
      record_metrics();
      next_metrics_t += cfg.metrics_period_s;
    }
  }

  void check_stuck() {
    if (cfg.stop_after_stuck_rounds > 0 && stuck_rounds >= cfg.stop_after_stuck_rounds) {
      summary.stopped_early = true;
      done = true;
    }
  }

  bool step() {
    if (done) return false;
    const double next_t = static_cast<double>(tick) * period_s();
    if (next_t > cfg.duration_s + 1e-9) {
      done = true;
      return false;
    }
    t = next_t;
    // The next tick's pose is known unless this tick plans (the plan replaces the trajectory from
    // t on): then its sensing runs beside this tick's mapping, with the same results as in turn.
    Sensed sensed = prefetched ? std::move(*prefetched) : sense(tick, t);
    prefetched.reset();
    const double after_t = static_cast<double>(tick + 1) * period_s();
    const bool plan_due = t + 1e-9 >= next_plan_t;
    if (runtime.threads().threads() > 1 && !plan_due && after_t <= cfg.duration_s + 1e-9)
      runtime.threads().run_beside([&] { prefetched = sense(tick + 1, after_t); }, [&] { map_sensed(sensed); });
    else
      map_sensed(sensed);
    if (hooks.tick && !hooks.tick(t, trajectory.at(t - trajectory_t0), robot)) done = true;
    if (plan_due) {
      plan();
      next_plan_t += cfg.onboard.planner.primitives.replan_period_s;
      check_stuck();
    }
    ++tick;
    return !done;
  }

  RunSummary finish(double wall_s) {
    RunSummary s = summary;
    s.duration_s = t;
    s.bytes_sent = ledger.total_bytes(method);
    s.bytes_raw = ledger.total_bytes("raw");
    s.entropy_end_nats = entropy.entropy_nats();
    s.explored_m3 = entropy.explored_volume_m3();
    s.keyframes = robot.gmm_map().size();
    s.link = link_summary();
    s.after_complete = to_string(cfg.after_complete);
    s.wall_s = wall_s;
    s.stage_profile = nlohmann::json::array();
    for (const auto& st : runtime.profiler().stats())
      s.stage_profile.push_back(
          {{"name", st.name}, {"calls", st.calls}, {"mean_s", st.mean_s}, {"p95_s", st.p95_s}, {"total_s", st.total_s}});
    return s;
  }
};

Explorer::Explorer(rt::Runtime& runtime, const sim::World& world, const sim::StartPose& start, ExplorerConfig config)
    : s_(std::make_unique<State>(runtime, world, start, std::move(config))) {}

Explorer::~Explorer() = default;

bool Explorer::step() { return s_->step(); }
void Explorer::set_observer(ExplorerObserver observer) { s_->observer = std::move(observer); }
void Explorer::set_delivery_observer(std::function<void(const link::QueuedMessage&)> delivered) {
  s_->delivery_observer = std::move(delivered);
}
void Explorer::set_hooks(ExplorerHooks hooks) { s_->hooks = std::move(hooks); }

RunSummary Explorer::run(RunRecorder* recorder, const std::function<void(const Progress&)>& progress) {
  const auto wall0 = std::chrono::steady_clock::now();
  s_->recorder = recorder;
  s_->progress = &progress;
  while (s_->step()) {
  }
  if (s_->last_metrics_t < s_->t) s_->record_metrics();  // the final state always has a row
  s_->score_link();
  const RunSummary summary =
      s_->finish(std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count());
  if (recorder) recorder->summary(summary);
  s_->recorder = nullptr;
  s_->progress = nullptr;
  return summary;
}

namespace {

/// A copy of the local grid for the planning task, so mapping can go on while it plans.
struct GridSnapshot {
  GridView view;
  std::vector<float> log_odds;
  std::vector<std::uint8_t> observed;

  explicit GridSnapshot(const LocalGrid& grid)
      : view(grid.view()),
        log_odds(grid.log_odds().begin(), grid.log_odds().end()),
        observed(grid.observed().begin(), grid.observed().end()) {
    view.log_odds = log_odds.data();
    view.observed = observed.data();
  }
};

}  // namespace

RunSummary Explorer::run_realtime(RunRecorder* recorder, const std::function<void(const Progress&)>& progress) {
  State& s = *s_;
  s.recorder = recorder;
  s.progress = &progress;
  using Clock = std::chrono::steady_clock;
  const auto wall0 = Clock::now();
  const double period = s.period_s();
  // A plan requested at t_req starts from the predicted state half a planning round later, so the
  // switch to it is seamless if it is ready by then; later plans are discarded (the vehicle keeps
  // the current primitive, whose stopping primitive was checked) and a new one is requested.
  const double lookahead_s = 0.5 * s.cfg.onboard.planner.primitives.replan_period_s;
  const bool concurrent = s.runtime.threads().threads() > 1;
  const auto final_tick = static_cast<std::uint64_t>(std::floor(s.cfg.duration_s / period + 1e-9));

  struct PendingPlan {
    double start_t = 0.0;
    planner::PlanResult result;
    bool ready = false;
  };
  std::mutex pending_mutex;
  std::optional<PendingPlan> pending;  // guarded by pending_mutex
  std::atomic<bool> planning{false};

  s.runtime.threads().run([&] {
    tbb::task_group tasks;
    std::uint64_t last_tick = 0;
    bool first = true;
    while (!s.done) {
      // Simulated time is wall time: the tick due now. Ticks that passed while mapping overran are
      // dropped: the newest scan is worth more than a late one.
      const double elapsed = std::chrono::duration<double>(Clock::now() - wall0).count();
      auto due = static_cast<std::uint64_t>(std::floor(elapsed / period));
      if (!first && due <= last_tick) {
        std::this_thread::sleep_until(wall0 + std::chrono::duration_cast<Clock::duration>(
                                                  std::chrono::duration<double>(static_cast<double>(last_tick + 1) * period)));
        due = last_tick + 1;
      }
      // Ticks skipped up to the last one of the run count as dropped (not those beyond its end).
      const std::uint64_t skipped_to = std::min(due, final_tick + 1);
      if (!first && skipped_to > last_tick + 1) s.summary.frames_dropped += skipped_to - last_tick - 1;
      first = false;
      last_tick = due;
      if (due > final_tick) break;
      s.tick = due;
      s.t = static_cast<double>(due) * period;

      // Adopt a finished plan at its start time; drop one that finished too late.
      {
        std::lock_guard lock(pending_mutex);
        if (pending && pending->ready) {
          if (pending->start_t + 1e-9 < s.t - period) {
            ++s.summary.plans_late;
            pending.reset();
          } else if (s.t + 1e-9 >= pending->start_t) {
            const planner::State st = s.trajectory.at(s.t - s.trajectory_t0);
            s.adopt(pending->result, pending->start_t, st);
            pending.reset();
            s.check_stuck();
          }
        }
      }

      s.sense_and_map();

      if (s.t + 1e-9 >= s.next_plan_t && !planning.load()) {
        s.next_plan_t = s.t + s.cfg.onboard.planner.primitives.replan_period_s;
        const double start_t = s.t + lookahead_s;
        const planner::State start = s.trajectory.at(start_t - s.trajectory_t0);
        auto snapshot = std::make_shared<GridSnapshot>(s.robot.local_grid());
        planning.store(true);
        auto job = [&, snapshot, start, start_t] {
          rt::ScopedTimer timer(&s.runtime.profiler(), "plan");
          PendingPlan p;
          p.start_t = start_t;
          p.result = s.robot.plan(snapshot->view, start);
          p.ready = true;
          {
            std::lock_guard lock(pending_mutex);
            pending = std::move(p);
          }
          planning.store(false);
        };
        if (concurrent)
          tasks.run(job);
        else
          job();
      }
    }
    tasks.wait();
  });
  if (s.last_metrics_t < s.t) s.record_metrics();
  s.score_link();
  const RunSummary summary = s.finish(std::chrono::duration<double>(Clock::now() - wall0).count());
  if (recorder) recorder->summary(summary);
  s.recorder = nullptr;
  s.progress = nullptr;
  return summary;
}

double Explorer::time_s() const { return s_->t; }
const onboard::Onboard& Explorer::onboard() const { return s_->robot; }
const GmmMap& Explorer::gmm_map() const { return s_->robot.gmm_map(); }
const OgMap& Explorer::og_map() const { return s_->robot.og_map(); }
const LocalGrid& Explorer::local_grid() const { return s_->robot.local_grid(); }
const EntropyGrid& Explorer::entropy_grid() const { return s_->entropy; }
const Ledger& Explorer::ledger() const { return s_->ledger; }
const link::BaseStation& Explorer::base_station() const { return s_->station; }
const std::vector<LinkRecord>& Explorer::link_log() const { return s_->link_log; }
const ExplorerConfig& Explorer::config() const { return s_->cfg; }
const Box& Explorer::bounds() const { return *s_->cfg.bounds; }
RunSummary Explorer::summary() const { return s_->finish(0.0); }

}  // namespace gmmx::explore
