#pragma once
// The base station's receiving side (docs/team.md, "Base station"): every keyframe of every robot
// into a KeyframeStore, keyed by (robot id, keyframe id), so duplicates and reordering change
// nothing; the robots' reported publication counts, and resend requests for the gaps. A restarted
// station recovers the map from the robots' transient-local history. The map products are written
// from the store (pipeline/team/team_map.h).

#include <atomic>
#include <chrono>
#include <cstdint>
#include <fstream>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

#include "pipeline/team/dds/bus.h"
#include "pipeline/team/keyframe_store.h"

namespace gmmx::team {

struct BaseStationConfig {
  std::uint32_t domain = 0;
  /// Stop once this many robots have reported `finished` and no gap is left in their sequences
  /// (after settle_s more); 0: run until stopped or timed out.
  int expected_robots = 0;
  double timeout_s = 0.0;        ///< wall seconds; 0: none
  double settle_s = 1.0;
  double resend_period_s = 1.0;  ///< wall seconds between requests for the same gaps

  void validate() const;  ///< throws std::invalid_argument naming the field
};

class BaseStation {
 public:
  /// Joins the domain; logs every arrival to DIR/arrivals.csv.
  BaseStation(BaseStationConfig config, const std::string& out_dir, const std::atomic<bool>* stop = nullptr);

  /// Receives until *stop, the timeout, or (expected_robots) every robot done. Returns why it ended:
  /// "stopped", "timeout" or "complete".
  std::string run();

  const KeyframeStore& store() const { return store_; }
  /// Per robot: received, reported published, missing ids, payload bytes, finished.
  nlohmann::json summary() const;

 private:
  void receive();
  void request_gaps();
  bool complete() const;
  double wall_s() const;

  BaseStationConfig cfg_;
  const std::atomic<bool>* stop_;
  Bus bus_;
  KeyframeStore store_;
  struct Robot {
    std::uint64_t published = 0;
    bool finished = false;
    double last_request_wall_s = -1.0;
    std::size_t resends_received = 0;
  };
  std::map<std::uint32_t, Robot> robots_;
  std::ofstream arrivals_;
  std::chrono::steady_clock::time_point wall0_;
  std::size_t rejected_ = 0;
  std::size_t requests_sent_ = 0;
};

}  // namespace gmmx::team
