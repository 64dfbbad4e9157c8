#pragma once
// The team's keyframes as a base station or a robot keeps them (docs/team.md): one entry per
// (robot id, keyframe id), inserted idempotently, so that duplicated, reordered and resent messages
// leave the same store as one clean delivery in order; the gaps in each robot's id sequence (what
// to ask a resend for); and the team-wide ids under which peers' keyframes enter a GMM map.
// Transport-free: the DDS side (pipeline/team/dds/) fills it.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <map>
#include <span>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "pipeline/keyframe.h"

namespace gmmx::team {

/// Robot ids are 0 .. kMaxRobotId; kBaseStationId names a base station (in resend requests).
inline constexpr std::uint32_t kMaxRobotId = (1u << 20) - 1;
inline constexpr std::uint32_t kBaseStationId = 0xFFFFFFFFu;
/// Keyframe ids of one robot are below 2^40 (a keyframe per 0.1 s for 3,000 years).
inline constexpr std::uint64_t kMaxKeyframeId = (std::uint64_t{1} << 40) - 1;

/// The id under which keyframe `keyframe_id` of robot `robot_id` enters a team map: (robot + 1) << 40
/// | keyframe id, unique over the team and never one of a robot's own ids (0, 1, 2, ...). Throws
/// std::invalid_argument above kMaxRobotId or kMaxKeyframeId.
std::uint64_t team_keyframe_id(std::uint32_t robot_id, std::uint64_t keyframe_id);

/// One keyframe as it travels (the fields of gmmx::msg::dds_::Keyframe_).
struct KeyframeMessage {
  std::uint32_t robot_id = 0;
  std::uint64_t keyframe_id = 0;
  double t_s = 0.0;
  Eigen::Vector3d sensor_origin = Eigen::Vector3d::Zero();
  bool resend = false;
  std::vector<std::uint8_t> payload;  ///< one link-format keyframe message
};

class KeyframeStore {
 public:
  enum class Insert {
    New,        ///< stored
    Duplicate,  ///< the same payload was stored before: nothing changes
    Conflict,   ///< another payload under the same (robot, id): the first is kept
  };

  /// Decodes the payload (link::decode_keyframe) and stores it under (robot id, keyframe id). Throws
  /// link::LinkError on bad bytes and std::invalid_argument on ids out of range or a header whose
  /// time or sensor origin does not match the payload's (beyond 1e-6 s / 1e-6 m), before storing.
  Insert insert(const KeyframeMessage& message);

  bool contains(std::uint32_t robot_id, std::uint64_t keyframe_id) const;
  std::size_t size() const { return entries_.size(); }
  std::vector<std::uint32_t> robots() const;
  std::size_t count(std::uint32_t robot_id) const;
  std::uint64_t payload_bytes(std::uint32_t robot_id) const;
  std::size_t duplicates() const { return duplicates_; }
  std::size_t conflicts() const { return conflicts_; }

  /// Ids of robot_id's sequence 0 .. max(published, highest held + 1) - 1 that are not held,
  /// ascending; `published` is what the robot reported it published (0: unknown).
  std::vector<std::uint64_t> missing(std::uint32_t robot_id, std::uint64_t published = 0) const;

  struct Entry {
    KeyframeMessage message;
    Keyframe keyframe;  ///< decoded, its id the team id (team_keyframe_id)
  };
  /// Every entry, ordered by (robot id, keyframe id): the same order whatever the arrival order.
  const std::map<std::pair<std::uint32_t, std::uint64_t>, Entry>& entries() const { return entries_; }
  const Entry* find(std::uint32_t robot_id, std::uint64_t keyframe_id) const;
  /// The decoded keyframes in entries() order.
  std::vector<Keyframe> keyframes() const;

 private:
  std::map<std::pair<std::uint32_t, std::uint64_t>, Entry> entries_;
  std::size_t duplicates_ = 0;
  std::size_t conflicts_ = 0;
};

/// Faults injected into what a process publishes (docs/team.md, "Faults"): each decision is a
/// Philox draw keyed by the seed and counted by (stream, sequence, attempt), so a run is repeatable
/// and a resend (another attempt) is decided afresh.
struct FaultConfig {
  double drop_rate = 0.0;       ///< probability that a publication is not sent
  double duplicate_rate = 0.0;  ///< probability that a sent publication is sent twice
  /// Publications held back and released in a random order: each new one releases one of the
  /// reorder_window + 1 held at random (0: in order).
  int reorder_window = 0;
  std::uint64_t seed = 1;

  /// Throws std::invalid_argument naming the field (rates outside [0, 1), a negative window).
  void validate() const;
  bool any() const { return drop_rate > 0.0 || duplicate_rate > 0.0 || reorder_window > 0; }
};

/// Uniform in [0, 1) from Philox4x32-10 keyed by seed, counter (stream, sequence, attempt, salt).
double fault_uniform(std::uint64_t seed, std::uint32_t stream, std::uint64_t sequence, std::uint32_t attempt,
                     std::uint32_t salt);

/// Applies FaultConfig to a stream of publications of T: push() returns what goes out now (none,
/// one or two copies, possibly of an earlier held item); flush() releases what is held.
template <class T>
class FaultQueue {
 public:
  FaultQueue(FaultConfig config, std::uint32_t stream) : config_((config.validate(), config)), stream_(stream) {}

  std::vector<T> push(T item, std::uint64_t sequence, std::uint32_t attempt = 0) {
    std::vector<T> out;
    if (config_.drop_rate > 0.0 && fault_uniform(config_.seed, stream_, sequence, attempt, 0) < config_.drop_rate) return out;
    const int copies = config_.duplicate_rate > 0.0 &&
                               fault_uniform(config_.seed, stream_, sequence, attempt, 1) < config_.duplicate_rate
                           ? 2
                           : 1;
    for (int c = 0; c < copies; ++c) held_.push_back(item);
    while (held_.size() > static_cast<std::size_t>(config_.reorder_window)) {
      const double u = fault_uniform(config_.seed, stream_, sequence, attempt, 2 + static_cast<std::uint32_t>(out.size()));
      const auto k = std::min(held_.size() - 1, static_cast<std::size_t>(u * static_cast<double>(held_.size())));
      out.push_back(std::move(held_[k]));
      held_.erase(held_.begin() + static_cast<std::ptrdiff_t>(k));
    }
    return out;
  }
  std::vector<T> flush() { return std::exchange(held_, {}); }
  std::size_t held() const { return held_.size(); }

 private:
  FaultConfig config_;
  std::uint32_t stream_;
  std::vector<T> held_;
};

}  // namespace gmmx::team
