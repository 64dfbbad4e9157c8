#include "pipeline/team/dds/team_robot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <thread>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"

namespace gmmx::team {

namespace {

constexpr std::uint32_t kKeyframeStream = 0;
constexpr std::uint32_t kStateStream = 1;
/// Most ids one resend request names (a request stays far below a keyframe's size).
constexpr std::size_t kMaxRequestIds = 256;

double epoch_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

void TeamRobotConfig::validate() const {
  if (robot_id > kMaxRobotId) throw std::invalid_argument("--id must be at most " + std::to_string(kMaxRobotId));
  auto non_negative = [](double v, const char* name) {
    if (!(std::isfinite(v) && v >= 0.0)) throw std::invalid_argument(std::string("TeamRobotConfig.") + name + " must be >= 0 and finite");
  };
  non_negative(rate, "rate");
  non_negative(linger_s, "linger_s");
  auto positive = [](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0.0)) throw std::invalid_argument(std::string("TeamRobotConfig.") + name + " must be positive and finite");
  };
  positive(state_period_s, "state_period_s");
  positive(peer_timeout_s, "peer_timeout_s");
  positive(resend_period_s, "resend_period_s");
  non_negative(relay_after_s, "relay_after_s");
  if (path_samples < 2 || path_samples > 1000) throw std::invalid_argument("TeamRobotConfig.path_samples must lie in 2 .. 1000");
  coordination.validate();
  faults.validate();
}

TeamRobot::TeamRobot(TeamRobotConfig config, const std::string& out_dir, const std::atomic<bool>* stop)
    : cfg_((config.validate(), config)),
      out_dir_(out_dir),
      stop_(stop),
      bus_(cfg_.domain, cfg_.robot_id),
      keyframe_faults_(cfg_.faults, kKeyframeStream),
      published_csv_(out_dir + "/published.csv"),
      wall0_(std::chrono::steady_clock::now()),
      start_epoch_s_(epoch_s()) {
  cfg_.coordination.self_id = cfg_.robot_id;
  if (!published_csv_) throw std::runtime_error("cannot write " + out_dir + "/published.csv");
  published_csv_ << "keyframe_id,t_s,bytes,epoch_s\n" << std::flush;
}

TeamRobot::~TeamRobot() = default;

double TeamRobot::wall_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0_).count();
}

explore::ExplorerObserver TeamRobot::observer() {
  explore::ExplorerObserver o;
  o.plan = [this](const planner::State&, const planner::PlanResult& r) { on_plan(r); };
  return o;
}

explore::ExplorerHooks TeamRobot::hooks() {
  explore::ExplorerHooks h;
  h.message = [this](const onboard::OutboxMessage& m) { on_message(m); };
  h.tick = [this](double t, const planner::State& s, onboard::Onboard& robot) { return tick(t, s, robot); };
  return h;
}

void TeamRobot::on_message(const onboard::OutboxMessage& m) {
  if (m.kind != link::MessageKind::Keyframe) throw std::invalid_argument("gmmx robot: the team shares GMM keyframes (MCG mode)");
  const Keyframe kf = link::decode_keyframe(m.bytes);
  KeyframeMessage km;
  km.robot_id = cfg_.robot_id;
  km.keyframe_id = m.id;
  km.t_s = m.t;
  km.sensor_origin = kf.T_W_S.translation();
  km.payload = m.bytes;
  own_[m.id] = km;
  send_keyframe(km, attempts_[m.id]++);
}

void TeamRobot::on_plan(const planner::PlanResult& r) {
  const planner::MotionPrimitive& p = r.trajectory;
  path_.clear();
  const int n = cfg_.path_samples - 1;
  for (int k = 0; k <= n; ++k) path_.push_back(p.derivative(0, p.duration_s() * k / n).head<3>());
  goal_ = path_.back();
  has_goal_ = true;
  plan_pending_ = true;
}

void TeamRobot::send_keyframe(const KeyframeMessage& m, std::uint32_t attempt) {
  const std::size_t held = keyframe_faults_.held();
  std::vector<KeyframeMessage> out = keyframe_faults_.push(m, m.keyframe_id, attempt);
  if (out.empty() && keyframe_faults_.held() == held) ++keyframes_dropped_;
  for (const auto& k : out) write_keyframe(k);
}

void TeamRobot::write_keyframe(const KeyframeMessage& m) {
  if (!bus_.publish(m)) {
    ++writes_failed_;
    return;
  }
  bytes_published_ += m.payload.size();
  if (!written_[m.keyframe_id]) {
    written_[m.keyframe_id] = true;
    char line[128];
    std::snprintf(line, sizeof line, "%llu,%.3f,%zu,%.6f\n", static_cast<unsigned long long>(m.keyframe_id), m.t_s,
                  m.payload.size(), epoch_s());
    published_csv_ << line << std::flush;  // kept up to date: a robot may be killed at any time
  }
}

void TeamRobot::receive(onboard::Onboard* robot) {
  for (const KeyframeMessage& m : bus_.take_keyframes()) {
    ++received_;
    KeyframeStore::Insert r{};
    try {
      r = peers_store_.insert(m);
    } catch (const std::exception&) {
      ++rejected_;  // bad bytes or inconsistent header: the store is unchanged
      continue;
    }
    if (r != KeyframeStore::Insert::New) continue;
    const KeyframeStore::Entry* e = peers_store_.find(m.robot_id, m.keyframe_id);
    if (robot) {
      robot->merge_keyframe(e->keyframe);
      ++merged_;
    } else {
      ++merged_late_;
    }
  }
  const double now = wall_s();
  for (RobotStateMessage& s : bus_.take_states()) {
    Peer& p = peers_[s.robot_id];
    if (p.received_wall_s > 0.0 && s.seq < p.state.seq) continue;  // an older state arriving late
    p.state = std::move(s);
    p.received_wall_s = now;
  }
  for (const ResendRequestMessage& rq : bus_.take_resend_requests()) {
    if (rq.robot_id != cfg_.robot_id) continue;
    for (std::uint64_t id : rq.keyframe_ids) {
      const auto it = own_.find(id);
      if (it == own_.end()) continue;
      KeyframeMessage m = it->second;
      m.resend = true;
      send_keyframe(m, attempts_[id]++);
      ++resends_answered_;
    }
  }
}

void TeamRobot::relay_gone_peers() {
  if (cfg_.relay_after_s <= 0.0) return;
  const double now = wall_s();
  auto silent = [&](const Peer& p) { return now - p.received_wall_s >= cfg_.relay_after_s; };
  // The lowest id among this robot and the peers still heard relays; the others leave it to it (a
  // second relay of the same keyframes would only be a duplicate, which receivers ignore).
  for (const auto& [id, p] : peers_)
    if (id < cfg_.robot_id && !silent(p)) return;
  for (auto& [id, p] : peers_) {
    if (p.relayed || !silent(p)) continue;
    p.relayed = true;
    for (const auto& [key, e] : peers_store_.entries()) {
      if (key.first != id) continue;
      KeyframeMessage m = e.message;
      m.resend = true;
      if (!bus_.publish(m)) {
        ++writes_failed_;
        continue;
      }
      ++relayed_;
      bytes_relayed_ += m.payload.size();
    }
  }
}

void TeamRobot::request_gaps() {
  const double now = wall_s();
  std::vector<std::uint32_t> robots = peers_store_.robots();
  for (const auto& [id, p] : peers_) robots.push_back(id);
  std::sort(robots.begin(), robots.end());
  robots.erase(std::unique(robots.begin(), robots.end()), robots.end());
  for (std::uint32_t r : robots) {
    const auto p = peers_.find(r);
    const std::uint64_t published = p == peers_.end() ? 0 : p->second.state.keyframes_published;
    std::vector<std::uint64_t> gaps = peers_store_.missing(r, published);
    if (gaps.empty()) continue;
    double& last = last_request_wall_s_[r];
    if (last > 0.0 && now - last < cfg_.resend_period_s) continue;
    last = now;
    if (gaps.size() > kMaxRequestIds) gaps.resize(kMaxRequestIds);
    ResendRequestMessage rq{cfg_.robot_id, r, std::move(gaps)};
    if (bus_.publish(rq)) ++requests_sent_;
  }
}

void TeamRobot::publish_state(double t, const planner::State& state, bool finished) {
  RobotStateMessage s;
  s.robot_id = cfg_.robot_id;
  s.seq = state_seq_++;
  s.t_s = t;
  s.position = state.position;
  s.yaw_rad = state.yaw;
  s.has_goal = has_goal_ && !finished;
  s.goal = goal_;
  if (!finished) s.path = path_;
  s.keyframes_published = own_.size();  // ids 0 .. size - 1: the onboard module numbers them so
  s.finished = finished;
  if (cfg_.faults.drop_rate > 0.0 && fault_uniform(cfg_.faults.seed, kStateStream, s.seq, 0, 0) < cfg_.faults.drop_rate) {
    ++states_dropped_;
    return;
  }
  bus_.publish(s);
}

bool TeamRobot::tick(double t, const planner::State& state, onboard::Onboard& robot) {
  if (cfg_.rate > 0.0)
    std::this_thread::sleep_until(wall0_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                               std::chrono::duration<double>(t / cfg_.rate)));
  last_state_ = state;
  last_t_ = t;
  if (plan_pending_) {  // the coordination of the plan adopted since the last tick
    coordination_excluded_ += robot.last_coordination().excluded;
    coordination_rechosen_ += robot.last_coordination().rechosen ? 1 : 0;
    plan_pending_ = false;
  }
  receive(&robot);
  relay_gone_peers();
  request_gaps();
  if (t + 1e-9 >= next_state_t_) {
    publish_state(t, state, false);
    next_state_t_ += cfg_.state_period_s;
  }
  const double now = wall_s();
  std::vector<onboard::PeerState> fresh;
  for (auto& [id, p] : peers_) {
    if (now - p.received_wall_s > cfg_.peer_timeout_s || p.state.finished) continue;
    onboard::PeerState ps;
    ps.id = id;
    ps.position = p.state.position;
    if (p.state.has_goal) ps.goal = p.state.goal;
    ps.path = p.state.path;
    fresh.push_back(std::move(ps));
    const double d = (state.position - p.state.position).norm();
    if (p.min_distance_m < 0.0 || d < p.min_distance_m) p.min_distance_m = d;
  }
  robot.set_peers(std::move(fresh), cfg_.coordination);
  return !(stop_ && stop_->load());
}

void TeamRobot::finish() {
  for (const auto& m : keyframe_faults_.flush()) write_keyframe(m);
  const double end = wall_s() + cfg_.linger_s;
  double next_state = 0.0;
  while (wall_s() < end && !(stop_ && stop_->load())) {
    if (wall_s() >= next_state) {
      publish_state(last_t_, last_state_, true);
      next_state = wall_s() + 0.5;
    }
    bus_.wait(0.1);
    receive(nullptr);
    relay_gone_peers();
    request_gaps();
    for (const auto& m : keyframe_faults_.flush()) write_keyframe(m);  // resends answered meanwhile
  }
  std::string bytes;
  for (const auto& [id, m] : own_) bytes.append(m.payload.begin(), m.payload.end());
  io::write_file_bytes(out_dir_ + "/published.gmmx", bytes);
}

nlohmann::json TeamRobot::summary() const {
  nlohmann::json peers = nlohmann::json::object();
  double min_d = -1.0;
  for (const auto& [id, p] : peers_) {
    peers[std::to_string(id)] = {{"keyframes_received", peers_store_.count(id)},
                                 {"keyframes_published", p.state.keyframes_published},
                                 {"min_distance_m", p.min_distance_m}};
    if (p.min_distance_m >= 0.0 && (min_d < 0.0 || p.min_distance_m < min_d)) min_d = p.min_distance_m;
  }
  std::uint64_t keyframe_bytes = 0;
  for (const auto& [id, m] : own_) keyframe_bytes += m.payload.size();
  nlohmann::json held = nlohmann::json::object();  // peers' keyframes in the store, by robot
  for (std::uint32_t r : peers_store_.robots()) held[std::to_string(r)] = peers_store_.count(r);
  return {{"robot_id", cfg_.robot_id},
          {"domain", cfg_.domain},
          {"start_epoch_s", start_epoch_s_},
          {"keyframes_published", own_.size()},
          {"keyframes_written", written_.size()},
          {"keyframe_bytes", keyframe_bytes},
          {"bytes_published", bytes_published_},
          {"keyframes_received", received_},
          {"keyframes_merged", merged_},
          {"keyframes_received_after_run", merged_late_},
          {"keyframes_rejected", rejected_},
          {"duplicates_received", peers_store_.duplicates()},
          {"conflicts_received", peers_store_.conflicts()},
          {"resends_answered", resends_answered_},
          {"keyframes_relayed", relayed_},
          {"bytes_relayed", bytes_relayed_},
          {"keyframes_held", held},
          {"resend_requests_sent", requests_sent_},
          {"writes_failed", writes_failed_},
          {"keyframes_dropped_injected", keyframes_dropped_},
          {"states_dropped_injected", states_dropped_},
          {"coordination_excluded", coordination_excluded_},
          {"coordination_rechosen", coordination_rechosen_},
          {"min_peer_distance_m", min_d},
          {"peers", peers},
          {"faults",
           {{"drop_rate", cfg_.faults.drop_rate},
            {"duplicate_rate", cfg_.faults.duplicate_rate},
            {"reorder_window", cfg_.faults.reorder_window}}}};
}

}  // namespace gmmx::team
