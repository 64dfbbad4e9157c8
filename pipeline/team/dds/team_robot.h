#pragma once
// A robot of the team (docs/team.md, "Robot"): the hooks that put an Explorer's onboard module on
// the DDS topics. Per tick (step mode): pace simulated time to the wall clock, merge peers'
// keyframes (idempotently, by robot id and keyframe id) into the onboard map and local grid, take
// peers' states for coordination, answer resend requests for its own keyframes, ask for the gaps
// in its peers' sequences, and publish its own state; each keyframe of the outbox is published
// (through the fault injector, if configured) as it is produced. finish() flushes and stays on the
// bus for linger_s answering resend requests, so receivers can close their gaps.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <fstream>
#include <map>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "pipeline/explore/explorer.h"
#include "pipeline/team/dds/bus.h"
#include "pipeline/team/keyframe_store.h"

namespace gmmx::team {

struct TeamRobotConfig {
  std::uint32_t robot_id = 0;
  std::uint32_t domain = 0;
  /// Simulated seconds per wall second (1: real time, so the team's clocks agree); 0: unpaced.
  double rate = 1.0;
  double state_period_s = 0.5;    ///< simulated seconds between state messages
  double peer_timeout_s = 3.0;    ///< wall seconds after which a silent peer is ignored for coordination
  double resend_period_s = 1.0;   ///< wall seconds between requests for the same gaps
  /// Wall seconds after which a silent peer counts as gone: the robot with the lowest id still heard
  /// then republishes the gone peer's keyframes it holds, once, so that they stay in the durable
  /// history for robots and base stations that join later (a writer's history leaves with it).
  /// 0: never relay.
  double relay_after_s = 5.0;
  double linger_s = 3.0;          ///< wall seconds on the bus after the run
  int path_samples = 13;          ///< points of the chosen primitive in a state message
  onboard::CoordinationConfig coordination;
  FaultConfig faults;             ///< applied to keyframe and state publications

  void validate() const;  ///< throws std::invalid_argument naming the field
};

class TeamRobot {
 public:
  /// Joins the domain; writes DIR/published.csv as keyframes are first written to DDS.
  TeamRobot(TeamRobotConfig config, const std::string& out_dir, const std::atomic<bool>* stop = nullptr);
  ~TeamRobot();

  /// The hooks for Explorer::set_observer and Explorer::set_hooks.
  explore::ExplorerObserver observer();
  explore::ExplorerHooks hooks();

  /// After the run: releases held publications, reports `finished`, answers resend requests for
  /// linger_s, and writes DIR/published.gmmx (its own keyframe messages in id order).
  void finish();

  /// team.json's content: counts, keyframe_bytes (its keyframes' link bytes) and bytes_published
  /// (every write, resends and injected duplicates included), faults, the nearest approach to a peer.
  nlohmann::json summary() const;

 private:
  bool tick(double t, const planner::State& state, onboard::Onboard& robot);
  void on_message(const onboard::OutboxMessage& m);
  void on_plan(const planner::PlanResult& result);
  void send_keyframe(const KeyframeMessage& m, std::uint32_t attempt);
  void write_keyframe(const KeyframeMessage& m);
  void request_gaps();
  void publish_state(double t, const planner::State& state, bool finished);
  void receive(onboard::Onboard* robot);
  void relay_gone_peers();
  double wall_s() const;

  TeamRobotConfig cfg_;
  std::string out_dir_;
  const std::atomic<bool>* stop_;
  Bus bus_;
  FaultQueue<KeyframeMessage> keyframe_faults_;
  std::map<std::uint64_t, KeyframeMessage> own_;     ///< by keyframe id
  std::map<std::uint64_t, std::uint32_t> attempts_;  ///< sends per own keyframe id
  std::map<std::uint64_t, bool> written_;            ///< own ids written to DDS at least once
  KeyframeStore peers_store_;
  struct Peer {
    RobotStateMessage state;
    double received_wall_s = 0.0;
    double min_distance_m = -1.0;
    bool relayed = false;  ///< its keyframes were republished after it fell silent
  };
  std::map<std::uint32_t, Peer> peers_;
  std::map<std::uint32_t, double> last_request_wall_s_;
  std::ofstream published_csv_;
  std::chrono::steady_clock::time_point wall0_;
  std::uint64_t state_seq_ = 0;
  double next_state_t_ = 0.0;
  planner::State last_state_;
  double last_t_ = 0.0;
  bool has_goal_ = false;
  bool plan_pending_ = false;
  Eigen::Vector3d goal_ = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> path_;
  double start_epoch_s_ = 0.0;
  std::size_t relayed_ = 0;          ///< peers' keyframes republished after they fell silent
  std::uint64_t bytes_relayed_ = 0;
  std::size_t merged_ = 0;
  std::size_t merged_late_ = 0;  ///< received after the run (while lingering): in the store, not the map
  std::size_t received_ = 0;
  std::size_t rejected_ = 0;
  std::size_t resends_answered_ = 0;
  std::size_t requests_sent_ = 0;
  std::size_t writes_failed_ = 0;
  std::size_t keyframes_dropped_ = 0;
  std::size_t states_dropped_ = 0;
  std::size_t coordination_excluded_ = 0;
  std::size_t coordination_rechosen_ = 0;
  std::uint64_t bytes_published_ = 0;
};

}  // namespace gmmx::team
