#include "pipeline/team/keyframe_store.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <Random123/philox.h>

#include "pipeline/map/link.h"

namespace gmmx::team {

std::uint64_t team_keyframe_id(std::uint32_t robot_id, std::uint64_t keyframe_id) {
  if (robot_id > kMaxRobotId)
    throw std::invalid_argument("robot id " + std::to_string(robot_id) + " is above " + std::to_string(kMaxRobotId));
  if (keyframe_id > kMaxKeyframeId)
    throw std::invalid_argument("keyframe id " + std::to_string(keyframe_id) + " is above 2^40 - 1");
  return (static_cast<std::uint64_t>(robot_id) + 1) << 40 | keyframe_id;
}

KeyframeStore::Insert KeyframeStore::insert(const KeyframeMessage& m) {
  const std::uint64_t team_id = team_keyframe_id(m.robot_id, m.keyframe_id);
  const auto key = std::make_pair(m.robot_id, m.keyframe_id);
  if (const auto it = entries_.find(key); it != entries_.end()) {
    if (it->second.message.payload == m.payload) {
      ++duplicates_;
      return Insert::Duplicate;
    }
    ++conflicts_;
    return Insert::Conflict;
  }
  Keyframe kf = link::decode_keyframe(m.payload);
  const std::string who = "keyframe " + std::to_string(m.keyframe_id) + " of robot " + std::to_string(m.robot_id);
  if (kf.id != m.keyframe_id)
    throw std::invalid_argument(who + ": the payload carries keyframe id " + std::to_string(kf.id));
  if (!(std::abs(kf.t - m.t_s) <= 1e-6))
    throw std::invalid_argument(who + ": stamp " + std::to_string(m.t_s) + " s, payload " + std::to_string(kf.t) + " s");
  if (!((Eigen::Vector3d(kf.T_W_S.translation()) - m.sensor_origin).norm() <= 1e-6))
    throw std::invalid_argument(who + ": sensor_origin differs from the payload's pose");
  kf.id = team_id;
  entries_.emplace(key, Entry{m, std::move(kf)});
  return Insert::New;
}

bool KeyframeStore::contains(std::uint32_t robot_id, std::uint64_t keyframe_id) const {
  return entries_.count({robot_id, keyframe_id}) > 0;
}

const KeyframeStore::Entry* KeyframeStore::find(std::uint32_t robot_id, std::uint64_t keyframe_id) const {
  const auto it = entries_.find({robot_id, keyframe_id});
  return it == entries_.end() ? nullptr : &it->second;
}

std::vector<std::uint32_t> KeyframeStore::robots() const {
  std::vector<std::uint32_t> out;
  for (const auto& [key, e] : entries_)
    if (out.empty() || out.back() != key.first) out.push_back(key.first);
  return out;
}

std::size_t KeyframeStore::count(std::uint32_t robot_id) const {
  const auto lo = entries_.lower_bound({robot_id, 0});
  const auto hi = entries_.upper_bound({robot_id, kMaxKeyframeId});
  return static_cast<std::size_t>(std::distance(lo, hi));
}

std::uint64_t KeyframeStore::payload_bytes(std::uint32_t robot_id) const {
  std::uint64_t b = 0;
  for (auto it = entries_.lower_bound({robot_id, 0}); it != entries_.end() && it->first.first == robot_id; ++it)
    b += it->second.message.payload.size();
  return b;
}

std::vector<std::uint64_t> KeyframeStore::missing(std::uint32_t robot_id, std::uint64_t published) const {
  std::vector<std::uint64_t> out;
  std::uint64_t next = 0;
  for (auto it = entries_.lower_bound({robot_id, 0}); it != entries_.end() && it->first.first == robot_id; ++it) {
    for (std::uint64_t id = next; id < it->first.second; ++id) out.push_back(id);
    next = it->first.second + 1;
  }
  for (std::uint64_t id = next; id < published; ++id) out.push_back(id);
  return out;
}

std::vector<Keyframe> KeyframeStore::keyframes() const {
  std::vector<Keyframe> out;
  out.reserve(entries_.size());
  for (const auto& [key, e] : entries_) out.push_back(e.keyframe);
  return out;
}

void FaultConfig::validate() const {
  auto rate = [](double v, const char* name) {
    if (!(std::isfinite(v) && v >= 0.0 && v < 1.0))
      throw std::invalid_argument(std::string("FaultConfig.") + name + " must lie in [0, 1)");
  };
  rate(drop_rate, "drop_rate");
  rate(duplicate_rate, "duplicate_rate");
  if (reorder_window < 0 || reorder_window > 1000) throw std::invalid_argument("FaultConfig.reorder_window must lie in 0 .. 1000");
}

double fault_uniform(std::uint64_t seed, std::uint32_t stream, std::uint64_t sequence, std::uint32_t attempt,
                     std::uint32_t salt) {
  r123::Philox4x32 gen;
  const r123::Philox4x32::ctr_type ctr = {{stream, static_cast<std::uint32_t>(sequence),
                                           static_cast<std::uint32_t>(sequence >> 32) ^ (attempt << 16), salt}};
  const r123::Philox4x32::key_type key = {{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32)}};
  const auto r = gen(ctr, key);
  return static_cast<double>(r[0]) * 0x1p-32;  // [0, 1)
}

}  // namespace gmmx::team
