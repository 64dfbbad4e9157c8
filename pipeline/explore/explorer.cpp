#include "pipeline/explore/explorer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <thread>
#include <atomic>
#include <mutex>
#include <optional>

#include <tbb/task_group.h>

#include "pipeline/map/reconstruction.h"
#include "pipeline/map/scan_rays.h"
#include "pipeline/mapping/fit_scan.h"
#include "runtime/timer.h"

namespace gmmx::explore {

MapMode parse_mode(const std::string& text) {
  if (text == "mcg" || text == "MCG") return MapMode::Mcg;
  if (text == "og" || text == "OG") return MapMode::Og;
  throw std::invalid_argument("unknown mapping mode '" + text + "' (expected mcg or og)");
}

std::string to_string(MapMode m) { return m == MapMode::Mcg ? "mcg" : "og"; }

void ExplorerConfig::validate() const {
  auto positive = [](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0.0))
      throw std::invalid_argument(std::string("ExplorerConfig.") + name + " must be positive and finite");
  };
  positive(duration_s, "duration_s");
  positive(metrics_period_s, "metrics_period_s");
  positive(resample_ratio, "resample_ratio");
  if (!(std::isfinite(vehicle_radius_m) && vehicle_radius_m >= 0.0))
    throw std::invalid_argument("ExplorerConfig.vehicle_radius_m must be >= 0 and finite");
  if (!(std::isfinite(start_free_radius_m) && start_free_radius_m >= 0.0))
    throw std::invalid_argument("ExplorerConfig.start_free_radius_m must be >= 0 and finite");
  if (stop_after_stuck_rounds < 0) throw std::invalid_argument("ExplorerConfig.stop_after_stuck_rounds must be >= 0");
  if (!(std::isfinite(mapping.r_max_m) && mapping.r_max_m > 0.0))
    throw std::invalid_argument("ExplorerConfig.mapping.r_max_m must be positive");
  lidar.validate();
  map.validate();
  grid.validate();
  planner.validate();
}

namespace {

/// Distance up to which the clearance to the mesh is measured; farther counts as this far.
constexpr float kClearanceQueryRadiusM = 10.0f;
/// The vehicle counts as at rest (for the stuck test) below this speed.
constexpr double kRestSpeedMps = 0.05;

Pose pose_of(const planner::State& st) {
  Pose T = Pose::Identity();
  T.translate(st.position);
  T.rotate(Eigen::AngleAxisd(st.yaw, Eigen::Vector3d::UnitZ()));
  return T;
}

EntropyGridConfig entropy_config(const sim::World& world, const ExplorerConfig& c) {
  EntropyGridConfig e;
  e.bounds = world.bounds;
  e.resolution_m = c.grid.resolution_m;
  e.sensor.r_max_m = c.mapping.r_max_m;
  e.sensor.p_hit = c.grid.p_hit;
  e.sensor.p_miss = c.grid.p_miss;
  e.sensor.p_clamp_min = c.grid.p_clamp_min;
  e.sensor.p_clamp_max = c.grid.p_clamp_max;
  e.sensor.p_occupied = c.grid.p_occupied;
  return e;
}

OgMapConfig og_config(const ExplorerConfig& c) {
  OgMapConfig o;
  o.resolution_m = c.grid.resolution_m;
  o.r_max_m = static_cast<float>(c.mapping.r_max_m);
  o.p_hit = c.grid.p_hit;
  o.p_miss = c.grid.p_miss;
  o.p_clamp_min = c.grid.p_clamp_min;
  o.p_clamp_max = c.grid.p_clamp_max;
  return o;
}

/// The configuration with the values that must agree made to agree: r_max and the seeds come from
/// mapping.r_max_m and seed.
ExplorerConfig normalised(ExplorerConfig c) {
  c.validate();
  c.map.r_max_m = c.mapping.r_max_m;
  c.planner.csqmi.r_max_m = static_cast<float>(c.mapping.r_max_m);
  c.lidar.seed = c.seed;
  c.mapping.em.seed = c.seed;
  return c;
}

/// OG mode's recenter: the novel boxes are filled from the global sparse map (what the robot keeps
/// onboard in the baseline), cell by cell on the shared world lattice.
void fill_from_sparse(LocalGrid& local, const SparseLogOddsGrid& global, const std::vector<NovelBox>& novel) {
  const GridSpec& spec = local.spec();
  auto log_odds = local.log_odds();
  auto observed = local.observed();
  for (const auto& nb : novel) {
    for (int z = nb.cells.lo.z(); z < nb.cells.hi.z(); ++z)
      for (int y = nb.cells.lo.y(); y < nb.cells.hi.y(); ++y)
        for (int x = nb.cells.lo.x(); x < nb.cells.hi.x(); ++x) {
          const Eigen::Vector3i key = local.origin_key() + Eigen::Vector3i(x, y, z);
          if (const auto l = global.log_odds(key)) {
            const std::size_t i = spec.linear(x, y, z);
            log_odds[i] = *l;
            observed[i] = 1;
          }
        }
  }
}

}  // namespace

struct Explorer::State {
  State(rt::Runtime& rt, const sim::World& w, const sim::StartPose& start, ExplorerConfig c)
      : runtime(rt),
        world(w),
        cfg(normalised(std::move(c))),
        caster(w.mesh),
        lidar(cfg.lidar),
        entropy(entropy_config(w, cfg)),
        local(cfg.grid, start.position_m),
        map(cfg.map),
        og(og_config(cfg)),
        planner(rt, cfg.planner) {
    if (!world.bounds.contains(start.position_m.cast<float>()))
      throw std::invalid_argument("start pose '" + start.name + "' lies outside the exploration bounds of " + world.name);
    const float clearance = caster.closest_distance(start.position_m.cast<float>(), kClearanceQueryRadiusM);
    if (static_cast<double>(clearance) < cfg.planner.collision_radius_m)
      throw std::invalid_argument("start pose '" + start.name + "' has only " + std::to_string(clearance) +
                                  " m clearance to the world (the planner needs " +
                                  std::to_string(cfg.planner.collision_radius_m) + " m)");
    mark_free_ball(start.position_m, std::min(cfg.start_free_radius_m, static_cast<double>(clearance)));
    trajectory = planner::MotionPrimitive::stopping(planner::State::hover(start.position_m, start.yaw_rad),
                                                    cfg.planner.primitives.stop_duration_s);
    summary.mode = to_string(cfg.mode);
    summary.world = world.name;
    summary.seed = cfg.seed;
    summary.entropy_start_nats = entropy.entropy_nats();
    summary.min_clearance_m = kClearanceQueryRadiusM;
    summary.backend = runtime.describe();
    last_position = start.position_m;
    method = to_string(cfg.mode);
  }

  rt::Runtime& runtime;
  const sim::World& world;
  ExplorerConfig cfg;
  sim::RayCaster caster;
  sim::Lidar lidar;
  EntropyGrid entropy;
  LocalGrid local;
  GmmMap map;
  OgMap og;
  Ledger ledger;
  planner::Planner planner;
  std::string method;

  planner::MotionPrimitive trajectory;
  double trajectory_t0 = 0.0;
  std::uint64_t tick = 0;
  std::uint64_t next_keyframe_id = 0;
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

  double period_s() const { return 1.0 / cfg.lidar.rate_hz; }

  /// Marks the local-grid cells whose centres lie within radius of p as free (one miss update).
  void mark_free_ball(const Eigen::Vector3d& p, double radius_m) {
    const GridSpec& spec = local.spec();
    const Eigen::Vector3f c = p.cast<float>();
    const auto r = static_cast<float>(radius_m);
    const Eigen::Vector3i lo = spec.cell_of(c - Eigen::Vector3f::Constant(r)).cwiseMax(0);
    const Eigen::Vector3i hi = spec.cell_of(c + Eigen::Vector3f::Constant(r)).cwiseMin(spec.dims - Eigen::Vector3i::Ones());
    auto log_odds = local.log_odds();
    auto observed = local.observed();
    for (int z = lo.z(); z <= hi.z(); ++z)
      for (int y = lo.y(); y <= hi.y(); ++y)
        for (int x = lo.x(); x <= hi.x(); ++x) {
          if ((spec.center_of(x, y, z) - c).norm() > r) continue;
          const std::size_t i = spec.linear(x, y, z);
          log_odds[i] = local.log_odds_params().miss;
          observed[i] = 1;
        }
  }

  void map_mcg(const Frame& frame, const ScanRays& rays) {
    rt::Profiler* prof = &runtime.profiler();
    std::vector<NovelBox> novel;
    {
      rt::ScopedTimer timer(prof, "map.recenter");
      novel = local.recenter(frame.T_W_S);
    }
    if (!novel.empty() && !map.empty()) {
      rt::ScopedTimer timer(prof, "map.reconstruct");
      reconstruct_novel_boxes(runtime, map, local, novel, reconstruction_options());
    }
    const bool keyframe = map.is_new_keyframe(frame.T_W_S);
    if (keyframe || cfg.non_keyframes == NonKeyframeInsert::Fit) {
      mapping::FitResult fit;
      {
        rt::ScopedTimer timer(prof, "map.fit");
        fit = mapping::fit_scan(runtime, frame, cfg.mapping);
      }
      Keyframe kf = fit.keyframe(frame, next_keyframe_id);
      {
        rt::ScopedTimer timer(prof, "map.insert");
        insert_keyframe(runtime, kf, local, reconstruction_options());
      }
      if (keyframe) {
        rt::ScopedTimer timer(prof, "link.encode");
        const auto message = encode_keyframe(kf);
        ledger.record(method, message, frame.t);
        map.add(std::move(kf));
        ++next_keyframe_id;
      }
    } else if (cfg.non_keyframes == NonKeyframeInsert::Raw) {
      rt::ScopedTimer timer(prof, "map.insert");
      local.insert(runtime, rays.batch());
    }
  }

  void map_og(const Frame& frame, const ScanRays& rays) {
    rt::Profiler* prof = &runtime.profiler();
    {
      rt::ScopedTimer timer(prof, "map.recenter");
      const auto novel = local.recenter(frame.T_W_S);
      fill_from_sparse(local, og.global(), novel);
    }
    Changeset changes;
    {
      rt::ScopedTimer timer(prof, "map.insert");
      changes = og.insert_rays(runtime, rays.batch(), &local);
    }
    rt::ScopedTimer timer(prof, "link.encode");
    OgChangeset message;
    message.sequence = frame.sequence;
    message.t = frame.t;
    message.resolution_m = og.config().resolution_m;
    message.voxels.reserve(changes.size());
    for (const auto& c : changes) message.voxels.push_back({c.center.x(), c.center.y(), c.center.z(), c.log_odds});
    ledger.record(method, encode_changeset(message), frame.t);
  }

  ReconstructionOptions reconstruction_options() const {
    ReconstructionOptions o;
    o.seed = cfg.seed;
    o.sample_ratio = cfg.resample_ratio;
    return o;
  }

  void record_metrics() {
    MetricsSample m;
    m.t = t;
    m.entropy_nats = entropy.entropy_nats();
    m.explored_m3 = entropy.explored_volume_m3();
    m.bytes_sent = ledger.total_bytes(method);
    m.bytes_raw = ledger.total_bytes("raw");
    m.keyframes = map.size();
    m.components = map.component_count();
    m.frontier_cells = last_plan.frontier_cells;
    m.global_frontier_cells = last_plan.global_frontier_cells;
    m.frontiers_given_up = last_plan.frontiers_given_up;
    m.global_frontier = last_plan.global_frontier;
    last_metrics_t = t;
    if (recorder) recorder->metrics(m);
    if (progress && *progress) (*progress)(Progress{t, cfg.duration_s, m.entropy_nats, m.explored_m3, m.bytes_sent});
  }

  /// Adopts a planning round's result from t0 on; `current` is the state it replaces there.
  void adopt(const planner::PlanResult& result, double t0, const planner::State& current) {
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
  }

  void plan() {
    rt::ScopedTimer timer(&runtime.profiler(), "plan");
    const planner::State st = trajectory.at(t - trajectory_t0);
    adopt(planner.plan(local.view(), world.bounds, st), t, st);
  }

  /// Moves the vehicle to time t, scans, updates the metrics grid, the map and the local grid, and
  /// writes the trajectory and (when due) metrics rows.
  void sense_and_map() {
    const planner::State st = trajectory.at(t - trajectory_t0);
    const Pose T_W_S = pose_of(st);

    float clearance = 0.0f;
    {
      rt::ScopedTimer timer(&runtime.profiler(), "sim.clearance");
      clearance = std::min(kClearanceQueryRadiusM,
                           caster.closest_distance(st.position.cast<float>(), kClearanceQueryRadiusM));
    }
    summary.min_clearance_m = std::min(summary.min_clearance_m, static_cast<double>(clearance));
    const bool colliding = static_cast<double>(clearance) < cfg.vehicle_radius_m;
    if (colliding && !in_collision) ++summary.collisions;
    in_collision = colliding;
    summary.distance_travelled_m += (st.position - last_position).norm();
    last_position = st.position;

    Frame frame;
    {
      rt::ScopedTimer timer(&runtime.profiler(), "sim.lidar");
      frame = lidar.scan(caster, T_W_S, t, tick, &runtime.threads());
    }
    ScanRays rays;
    {
      rt::ScopedTimer timer(&runtime.profiler(), "map.split");
      rays = scan_rays(frame, static_cast<float>(cfg.mapping.r_max_m));
    }
    ledger.record("raw", MessageKind::RawScan, link::raw_scan_message_bytes(static_cast<std::size_t>(frame.points.cols())), t);
    // The evaluation's metrics grid and the map share nothing but the rays: the metrics update runs
    // as a task beside the mapping (each is deterministic on its own, so step mode stays so).
    runtime.threads().run_beside(
        [&] {
          rt::ScopedTimer timer(&runtime.profiler(), "metrics.entropy");
          entropy.insert_rays(runtime, rays.batch());
        },
        [&] {
          if (cfg.mode == MapMode::Mcg)
            map_mcg(frame, rays);
          else
            map_og(frame, rays);
        });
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
    sense_and_map();
    if (t + 1e-9 >= next_plan_t) {
      plan();
      next_plan_t += cfg.planner.primitives.replan_period_s;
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
    s.keyframes = map.size();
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

RunSummary Explorer::run(RunRecorder* recorder, const std::function<void(const Progress&)>& progress) {
  const auto wall0 = std::chrono::steady_clock::now();
  s_->recorder = recorder;
  s_->progress = &progress;
  while (s_->step()) {
  }
  if (s_->last_metrics_t < s_->t) s_->record_metrics();  // the final state always has a row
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
  const double lookahead_s = 0.5 * s.cfg.planner.primitives.replan_period_s;
  const bool concurrent = s.runtime.threads().threads() > 1;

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
      if (!first && due > last_tick + 1) s.summary.frames_dropped += due - last_tick - 1;
      first = false;
      last_tick = due;
      if (static_cast<double>(due) * period > s.cfg.duration_s + 1e-9) break;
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
        s.next_plan_t = s.t + s.cfg.planner.primitives.replan_period_s;
        const double start_t = s.t + lookahead_s;
        const planner::State start = s.trajectory.at(start_t - s.trajectory_t0);
        auto snapshot = std::make_shared<GridSnapshot>(s.local);
        planning.store(true);
        auto job = [&, snapshot, start, start_t] {
          rt::ScopedTimer timer(&s.runtime.profiler(), "plan");
          PendingPlan p;
          p.start_t = start_t;
          p.result = s.planner.plan(snapshot->view, s.world.bounds, start);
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
  const RunSummary summary = s.finish(std::chrono::duration<double>(Clock::now() - wall0).count());
  if (recorder) recorder->summary(summary);
  s.recorder = nullptr;
  s.progress = nullptr;
  return summary;
}

double Explorer::time_s() const { return s_->t; }
const GmmMap& Explorer::gmm_map() const { return s_->map; }
const OgMap& Explorer::og_map() const { return s_->og; }
const LocalGrid& Explorer::local_grid() const { return s_->local; }
const EntropyGrid& Explorer::entropy_grid() const { return s_->entropy; }
const Ledger& Explorer::ledger() const { return s_->ledger; }
const ExplorerConfig& Explorer::config() const { return s_->cfg; }
RunSummary Explorer::summary() const { return s_->finish(0.0); }

}  // namespace gmmx::explore
