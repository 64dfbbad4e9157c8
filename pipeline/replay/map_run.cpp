#include "pipeline/replay/map_run.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <thread>
#include <utility>

#include "pipeline/field_check.h"
#include "pipeline/io/input_limits.h"
#include "runtime/timer.h"

namespace gmmx::replay {

void MapRunConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  // The run sets onboard.bounds (the planner is off, they only need to be valid).
  onboard::OnboardConfig c = onboard;
  c.bounds = Box{Eigen::Vector3f::Constant(-1.0f), Eigen::Vector3f::Constant(1.0f)};
  c.validate(f.key("onboard"));
  if (onboard.mode != onboard::MapMode::Mcg) f.fail("onboard.mode", "must be mcg: gmmx map writes the GMM map");
  // max_frames (0: all): every value is valid.
}

namespace {

using Clock = std::chrono::steady_clock;

/// The onboard config of a run: the planner never plans, so the bounds are the coordinate limit.
onboard::OnboardConfig onboard_config(const MapRunConfig& c) {
  c.validate();
  onboard::OnboardConfig o = c.onboard;
  const auto lim = static_cast<float>(io::input_limits().max_coordinate_m);
  o.bounds = Box{Eigen::Vector3f::Constant(-lim), Eigen::Vector3f::Constant(lim)};
  return o;
}

StageTiming timing(std::string name, std::vector<double> samples) {
  StageTiming s;
  s.name = std::move(name);
  std::sort(samples.begin(), samples.end());
  s.scans = samples.size();
  s.p50_s = rt::nearest_rank(samples, 0.50);
  s.p95_s = rt::nearest_rank(samples, 0.95);
  s.max_s = samples.empty() ? 0.0 : samples.back();
  for (double v : samples) s.total_s += v;
  return s;
}

}  // namespace

nlohmann::json MapRunSummary::to_json() const {
  nlohmann::json stage_rows = nlohmann::json::array();
  for (const auto& s : stages)
    stage_rows.push_back({{"name", s.name},
                          {"scans", s.scans},
                          {"p50_ms", 1e3 * s.p50_s},
                          {"p95_ms", 1e3 * s.p95_s},
                          {"max_ms", 1e3 * s.max_s},
                          {"total_s", s.total_s}});
  nlohmann::json j = {{"source", source},
                      {"frames_read", frames_read},
                      {"scans", scans},
                      {"frames_dropped", frames_dropped},
                      {"points", points},
                      {"dropped_points", dropped_points},
                      {"keyframes", keyframes},
                      {"components", components},
                      {"bytes_sent", bytes_sent},
                      {"bytes_raw", bytes_raw},
                      {"t_first_s", t_first_s},
                      {"t_last_s", t_last_s},
                      {"wall_s", wall_s},
                      {"read_s", read_s},
                      {"stages", stage_rows}};
  j["error"] = error.empty() ? nlohmann::json(nullptr) : nlohmann::json(error);
  return j;
}

MapRun::MapRun(rt::Runtime& runtime, MapRunConfig config) : runtime_(runtime), cfg_(std::move(config)) {
  cfg_.validate();
}

MapRun::~MapRun() = default;

const std::vector<Keyframe>& MapRun::keyframes() const {
  static const std::vector<Keyframe> none;
  return robot_ ? robot_->gmm_map().keyframes() : none;
}

void MapRun::map_frame(const Frame& frame, MapRunSummary& summary) {
  if (!robot_) robot_ = std::make_unique<onboard::Onboard>(runtime_, onboard_config(cfg_), frame.T_W_S.translation());
  rt::Profiler& prof = runtime_.profiler();
  prof.reset();
  const auto start = Clock::now();
  const onboard::InsertReport report = robot_->insert(frame);
  const double scan_s = std::chrono::duration<double>(Clock::now() - start).count();
  // One sample per stage and scan: the stage's summed time in this scan.
  auto add = [&](const std::string& name, double s) {
    const auto it = std::find(stage_names_.begin(), stage_names_.end(), name);
    std::size_t i = static_cast<std::size_t>(it - stage_names_.begin());
    if (it == stage_names_.end()) {
      stage_names_.push_back(name);
      stage_samples_.emplace_back();
    }
    stage_samples_[i].push_back(s);
    total_.record(name, s);
  };
  add("scan", scan_s);
  for (const auto& st : prof.stats()) add(st.name, st.total_s);
  prof.reset();

  for (const auto& m : robot_->take_outbox()) ledger_.record("mcg", m.bytes, m.t - t0_);
  const auto n = static_cast<std::size_t>(frame.points.cols());
  ledger_.record("raw", link::MessageKind::RawScan, link::raw_scan_message_bytes(n), frame.t - t0_);
  ++summary.scans;
  summary.points += n - std::min(n, report.dropped);
  summary.dropped_points += report.dropped;
}

MapRunSummary MapRun::run(sim::Source& source, const std::function<void(const MapProgress&)>& progress) {
  if (ran_) throw std::logic_error("MapRun::run: a run maps its source once");
  ran_ = true;
  MapRunSummary summary;
  summary.source = source.describe();
  const auto wall0 = Clock::now();
  double read_s = 0.0;
  // Replay clock: wall time since the start less the time spent reading (see the file comment).
  auto replay_now = [&] { return std::chrono::duration<double>(Clock::now() - wall0).count() - read_s; };
  std::optional<Frame> pending;  // real time: arrived while mapping was busy
  double free_at = 0.0;          // real time: replay time when mapping was last free
  double last_t = 0.0;

  auto map_now = [&](const Frame& f) {
    map_frame(f, summary);
    free_at = replay_now();
  };
  try {
    while (cfg_.max_frames == 0 || summary.frames_read < cfg_.max_frames) {
      std::optional<Frame> frame;
      {
        const auto r0 = Clock::now();
        frame = source.next();
        read_s += std::chrono::duration<double>(Clock::now() - r0).count();
      }
      if (!frame) break;
      if (summary.frames_read == 0) {
        t0_ = frame->t;
        summary.t_first_s = frame->t;
      } else if (frame->t < last_t) {
        throw std::invalid_argument("frame " + std::to_string(summary.frames_read) + " (sequence " +
                                    std::to_string(frame->sequence) + "): time " + io::short_number(frame->t) +
                                    " s goes back from the previous frame's " + io::short_number(last_t) + " s");
      }
      last_t = frame->t;
      summary.t_last_s = frame->t;
      ++summary.frames_read;

      if (!cfg_.realtime) {
        map_now(*frame);
      } else {
        const double due = frame->t - t0_;
        if (pending) {
          if (due <= free_at) {
            // A newer frame arrived before mapping was free: it replaces the waiting one.
            ++summary.frames_dropped;
            pending = std::move(frame);
          } else {
            map_now(*pending);
            pending.reset();
          }
        }
        if (frame) {
          if (due < free_at) {
            pending = std::move(frame);
          } else {
            const double wait = due - replay_now();
            if (wait > 0.0) std::this_thread::sleep_for(std::chrono::duration<double>(wait));
            map_now(*frame);
          }
        }
      }
      if (progress) {
        const GmmMap* map = robot_ ? &robot_->gmm_map() : nullptr;
        progress(MapProgress{summary.frames_read, source.size(), map ? map->size() : 0, ledger_.total_bytes("mcg")});
      }
    }
    if (pending) map_now(*pending);
  } catch (const std::exception& e) {
    summary.error = e.what();
  }

  summary.wall_s = std::chrono::duration<double>(Clock::now() - wall0).count();
  summary.read_s = read_s;
  if (robot_) {
    summary.keyframes = robot_->gmm_map().size();
    summary.components = robot_->gmm_map().component_count();
  }
  summary.bytes_sent = ledger_.total_bytes("mcg");
  summary.bytes_raw = ledger_.total_bytes("raw");
  for (std::size_t i = 0; i < stage_names_.size(); ++i) summary.stages.push_back(timing(stage_names_[i], stage_samples_[i]));
  std::sort(summary.stages.begin(), summary.stages.end(), [](const StageTiming& a, const StageTiming& b) {
    return std::make_pair(a.name != "scan", a.name) < std::make_pair(b.name != "scan", b.name);
  });
  return summary;
}

Box map_extent(const GmmMap& map, double r_max_m, double resolution_m) {
  if (map.size() == 0) throw std::invalid_argument("map_extent: the map holds no keyframes");
  const auto grow = static_cast<float>(r_max_m + resolution_m);
  Box b;
  b.min = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  b.max = Eigen::Vector3f::Constant(std::numeric_limits<float>::lowest());
  for (const auto& kf : map.keyframes()) {
    const Eigen::Vector3f p = kf.T_W_S.translation().cast<float>();
    b.min = b.min.cwiseMin(p - Eigen::Vector3f::Constant(grow));
    b.max = b.max.cwiseMax(p + Eigen::Vector3f::Constant(grow));
  }
  return b;
}

}  // namespace gmmx::replay
