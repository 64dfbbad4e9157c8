#include "pipeline/team/dds/base_station.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace gmmx::team {

void BaseStationConfig::validate() const {
  if (expected_robots < 0) throw std::invalid_argument("BaseStationConfig.expected_robots must be >= 0");
  auto non_negative = [](double v, const char* name) {
    if (!(std::isfinite(v) && v >= 0.0)) throw std::invalid_argument(std::string("BaseStationConfig.") + name + " must be >= 0 and finite");
  };
  non_negative(timeout_s, "timeout_s");
  non_negative(settle_s, "settle_s");
  if (!(std::isfinite(resend_period_s) && resend_period_s > 0.0))
    throw std::invalid_argument("BaseStationConfig.resend_period_s must be positive and finite");
}

BaseStation::BaseStation(BaseStationConfig config, const std::string& out_dir, const std::atomic<bool>* stop)
    : cfg_((config.validate(), config)),
      stop_(stop),
      bus_(cfg_.domain, kBaseStationId),
      arrivals_(out_dir + "/arrivals.csv"),
      wall0_(std::chrono::steady_clock::now()) {
  if (!arrivals_) throw std::runtime_error("cannot write " + out_dir + "/arrivals.csv");
  arrivals_ << "wall_s,robot_id,keyframe_id,t_s,bytes,resend,result\n";
}

double BaseStation::wall_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0_).count();
}

void BaseStation::receive() {
  for (const KeyframeMessage& m : bus_.take_keyframes()) {
    const char* result = "new";
    try {
      switch (store_.insert(m)) {
        case KeyframeStore::Insert::New: break;
        case KeyframeStore::Insert::Duplicate: result = "duplicate"; break;
        case KeyframeStore::Insert::Conflict: result = "conflict"; break;
      }
    } catch (const std::exception&) {
      result = "rejected";
      ++rejected_;
    }
    Robot& r = robots_[m.robot_id];
    if (m.resend) ++r.resends_received;
    char line[160];
    std::snprintf(line, sizeof line, "%.3f,%u,%llu,%.3f,%zu,%d,%s\n", wall_s(), m.robot_id,
                  static_cast<unsigned long long>(m.keyframe_id), m.t_s, m.payload.size(), m.resend ? 1 : 0, result);
    arrivals_ << line;
  }
  arrivals_.flush();
  for (const RobotStateMessage& s : bus_.take_states()) {
    Robot& r = robots_[s.robot_id];
    r.published = std::max(r.published, s.keyframes_published);
    r.finished = r.finished || s.finished;
  }
  bus_.take_resend_requests();  // requests of other receivers: a base station holds no keyframes of its own
}

void BaseStation::request_gaps() {
  const double now = wall_s();
  for (std::uint32_t id : store_.robots()) robots_[id];
  for (auto& [id, r] : robots_) {
    std::vector<std::uint64_t> gaps = store_.missing(id, r.published);
    if (gaps.empty() || (r.last_request_wall_s >= 0.0 && now - r.last_request_wall_s < cfg_.resend_period_s)) continue;
    r.last_request_wall_s = now;
    if (gaps.size() > 256) gaps.resize(256);
    if (bus_.publish(ResendRequestMessage{kBaseStationId, id, std::move(gaps)})) ++requests_sent_;
  }
}

bool BaseStation::complete() const {
  if (cfg_.expected_robots <= 0) return false;
  int done = 0;
  for (const auto& [id, r] : robots_)
    if (r.finished && store_.missing(id, r.published).empty()) ++done;
  return done >= cfg_.expected_robots;
}

std::string BaseStation::run() {
  double complete_since = -1.0;
  for (;;) {
    if (stop_ && stop_->load()) return "stopped";
    if (cfg_.timeout_s > 0.0 && wall_s() >= cfg_.timeout_s) return "timeout";
    bus_.wait(0.1);
    receive();
    request_gaps();
    if (complete()) {
      if (complete_since < 0.0) complete_since = wall_s();
      if (wall_s() - complete_since >= cfg_.settle_s) return "complete";
    } else {
      complete_since = -1.0;
    }
  }
}

nlohmann::json BaseStation::summary() const {
  nlohmann::json robots = nlohmann::json::object();
  for (const auto& [id, r] : robots_) {
    const auto missing = store_.missing(id, r.published);
    robots[std::to_string(id)] = {{"keyframes", store_.count(id)},
                                  {"keyframes_reported_published", r.published},
                                  {"missing", missing},
                                  {"payload_bytes", store_.payload_bytes(id)},
                                  {"resends_received", r.resends_received},
                                  {"finished", r.finished}};
  }
  return {{"keyframes", store_.size()},
          {"duplicates_received", store_.duplicates()},
          {"conflicts_received", store_.conflicts()},
          {"rejected", rejected_},
          {"resend_requests_sent", requests_sent_},
          {"robots", robots}};
}

}  // namespace gmmx::team
