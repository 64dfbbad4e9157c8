#pragma once
// The team's three DDS topics on one Cyclone DDS participant (docs/team.md, "Topics"), behind an
// interface free of DDS types:
//   rt/gmmx/keyframes      gmmx::msg::dds_::Keyframe_       reliable, transient-local, keep all
//   rt/gmmx/robot_state    gmmx::msg::dds_::RobotState_     best effort, volatile
//   rt/gmmx/resend_request gmmx::msg::dds_::ResendRequest_  reliable, volatile
// Transient-local durability with keep-all history makes each robot's writer keep every keyframe
// it wrote, so a reader that joins later (a late robot, a restarted base station) receives them all
// from the writers still alive. Messages a process wrote itself are not returned to it.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/team/keyframe_store.h"

namespace gmmx::team {

struct RobotStateMessage {
  std::uint32_t robot_id = 0;
  std::uint64_t seq = 0;
  double t_s = 0.0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double yaw_rad = 0.0;
  bool has_goal = false;
  Eigen::Vector3d goal = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> path;
  std::uint64_t keyframes_published = 0;
  bool finished = false;
};

struct ResendRequestMessage {
  std::uint32_t requester_id = 0;
  std::uint32_t robot_id = 0;
  std::vector<std::uint64_t> keyframe_ids;
};

/// Topic names (ROS 2's mapping of /gmmx/...).
inline constexpr const char* kKeyframeTopic = "rt/gmmx/keyframes";
inline constexpr const char* kStateTopic = "rt/gmmx/robot_state";
inline constexpr const char* kResendTopic = "rt/gmmx/resend_request";

class Bus {
 public:
  /// Joins DDS domain `domain` (0 .. 232) as `self_id` (a robot id, or kBaseStationId). The
  /// transport's configuration (interfaces, discovery) comes from CYCLONEDDS_URI as usual. Throws
  /// std::runtime_error naming the DDS call that failed.
  Bus(std::uint32_t domain, std::uint32_t self_id);
  ~Bus();
  Bus(const Bus&) = delete;
  Bus& operator=(const Bus&) = delete;

  /// False when the writer could not take the message within its blocking time (counted as lost).
  bool publish(const KeyframeMessage& m);
  bool publish(const RobotStateMessage& m);
  bool publish(const ResendRequestMessage& m);

  /// Everything received since the last call, in arrival order; other processes' messages only.
  std::vector<KeyframeMessage> take_keyframes();
  std::vector<RobotStateMessage> take_states();
  std::vector<ResendRequestMessage> take_resend_requests();

  /// Blocks until data arrives on any topic or timeout_s passes.
  void wait(double timeout_s);

  /// Remote readers matched by the keyframe writer (for waiting on discovery).
  int keyframe_readers() const;
  std::uint32_t self_id() const { return self_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::uint32_t self_;
};

/// A CYCLONEDDS_URI configuration that keeps DDS on the loopback interface: no multicast, unicast
/// discovery of 127.0.0.1 participants (indices up to max_participants). For tests and one-host teams.
std::string loopback_config(int max_participants = 32);

}  // namespace gmmx::team
