#include "pipeline/team/dds/bus.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <dds/dds.h>

#include "team_msgs.h"

namespace gmmx::team {

namespace {

dds_entity_t check(dds_entity_t e, const char* what) {
  if (e < 0) throw std::runtime_error(std::string("DDS: ") + what + " failed: " + dds_strretcode(e));
  return e;
}

builtin_interfaces_msg_dds__Time_ to_time(double t_s) {
  builtin_interfaces_msg_dds__Time_ s{};
  const double sec = std::floor(t_s);
  s.sec = static_cast<std::int32_t>(sec);
  s.nanosec = static_cast<std::uint32_t>(std::min(999999999.0, std::round((t_s - sec) * 1e9)));
  return s;
}

double from_time(const builtin_interfaces_msg_dds__Time_& s) { return s.sec + 1e-9 * s.nanosec; }

geometry_msgs_msg_dds__Point_ to_point(const Eigen::Vector3d& p) { return {p.x(), p.y(), p.z()}; }
Eigen::Vector3d from_point(const geometry_msgs_msg_dds__Point_& p) { return {p.x, p.y, p.z}; }

/// Owns a dds_qos_t.
struct Qos {
  dds_qos_t* q = dds_create_qos();
  ~Qos() { dds_delete_qos(q); }
  Qos(const Qos&) = delete;
  Qos& operator=(const Qos&) = delete;
  Qos() = default;
};

/// Takes every sample available on reader, calling f(const T&) for each valid one.
template <class T, class F>
void take_all(dds_entity_t reader, F&& f) {
  constexpr int kBatch = 64;
  for (;;) {
    void* samples[kBatch] = {nullptr};
    dds_sample_info_t infos[kBatch];
    const dds_return_t n = dds_take(reader, samples, infos, kBatch, kBatch);
    if (n < 0) throw std::runtime_error(std::string("DDS: dds_take failed: ") + dds_strretcode(n));
    for (int i = 0; i < n; ++i)
      if (infos[i].valid_data) f(*static_cast<const T*>(samples[i]));
    if (n > 0) dds_return_loan(reader, samples, n);
    if (n < kBatch) return;
  }
}

}  // namespace

struct Bus::Impl {
  dds_entity_t participant = 0;
  dds_entity_t kf_writer = 0, kf_reader = 0;
  dds_entity_t st_writer = 0, st_reader = 0;
  dds_entity_t rq_writer = 0, rq_reader = 0;
  dds_entity_t waitset = 0;
};

Bus::Bus(std::uint32_t domain, std::uint32_t self_id) : impl_(std::make_unique<Impl>()), self_(self_id) {
  if (domain > 232) throw std::invalid_argument("DDS domain id " + std::to_string(domain) + " is above 232");
  Impl& d = *impl_;
  d.participant = check(dds_create_participant(domain, nullptr, nullptr), "dds_create_participant");
  try {
    Qos kf;
    dds_qset_reliability(kf.q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
    dds_qset_durability(kf.q, DDS_DURABILITY_TRANSIENT_LOCAL);
    dds_qset_history(kf.q, DDS_HISTORY_KEEP_ALL, 0);
    const dds_entity_t kf_topic =
        check(dds_create_topic(d.participant, &gmmx_msg_dds__Keyframe__desc, kKeyframeTopic, kf.q, nullptr), "create keyframe topic");
    d.kf_writer = check(dds_create_writer(d.participant, kf_topic, kf.q, nullptr), "create keyframe writer");
    d.kf_reader = check(dds_create_reader(d.participant, kf_topic, kf.q, nullptr), "create keyframe reader");

    Qos st;
    dds_qset_reliability(st.q, DDS_RELIABILITY_BEST_EFFORT, 0);
    dds_qset_durability(st.q, DDS_DURABILITY_VOLATILE);
    dds_qset_history(st.q, DDS_HISTORY_KEEP_LAST, 256);
    const dds_entity_t st_topic =
        check(dds_create_topic(d.participant, &gmmx_msg_dds__RobotState__desc, kStateTopic, st.q, nullptr), "create state topic");
    d.st_writer = check(dds_create_writer(d.participant, st_topic, st.q, nullptr), "create state writer");
    d.st_reader = check(dds_create_reader(d.participant, st_topic, st.q, nullptr), "create state reader");

    Qos rq;
    dds_qset_reliability(rq.q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
    dds_qset_durability(rq.q, DDS_DURABILITY_VOLATILE);
    dds_qset_history(rq.q, DDS_HISTORY_KEEP_ALL, 0);
    const dds_entity_t rq_topic = check(
        dds_create_topic(d.participant, &gmmx_msg_dds__ResendRequest__desc, kResendTopic, rq.q, nullptr), "create resend topic");
    d.rq_writer = check(dds_create_writer(d.participant, rq_topic, rq.q, nullptr), "create resend writer");
    d.rq_reader = check(dds_create_reader(d.participant, rq_topic, rq.q, nullptr), "create resend reader");

    d.waitset = check(dds_create_waitset(d.participant), "dds_create_waitset");
    for (dds_entity_t r : {d.kf_reader, d.st_reader, d.rq_reader}) {
      const dds_entity_t cond = check(dds_create_readcondition(r, DDS_ANY_STATE), "dds_create_readcondition");
      check(dds_waitset_attach(d.waitset, cond, r), "dds_waitset_attach");
    }
  } catch (...) {
    dds_delete(d.participant);
    throw;
  }
}

Bus::~Bus() { dds_delete(impl_->participant); }

bool Bus::publish(const KeyframeMessage& m) {
  gmmx_msg_dds__Keyframe_ s{};
  s.robot_id = m.robot_id;
  s.keyframe_id = m.keyframe_id;
  s.stamp = to_time(m.t_s);
  s.sensor_origin = to_point(m.sensor_origin);
  s.resend = m.resend;
  s.payload._buffer = const_cast<std::uint8_t*>(m.payload.data());
  s.payload._length = s.payload._maximum = static_cast<std::uint32_t>(m.payload.size());
  s.payload._release = false;
  return dds_write(impl_->kf_writer, &s) == DDS_RETCODE_OK;
}

bool Bus::publish(const RobotStateMessage& m) {
  std::vector<geometry_msgs_msg_dds__Point_> path;
  path.reserve(m.path.size());
  for (const auto& p : m.path) path.push_back(to_point(p));
  gmmx_msg_dds__RobotState_ s{};
  s.robot_id = m.robot_id;
  s.seq = m.seq;
  s.stamp = to_time(m.t_s);
  s.position = to_point(m.position);
  s.yaw = m.yaw_rad;
  s.has_goal = m.has_goal;
  s.goal = to_point(m.goal);
  s.path._buffer = path.data();
  s.path._length = s.path._maximum = static_cast<std::uint32_t>(path.size());
  s.path._release = false;
  s.keyframes_published = m.keyframes_published;
  s.finished = m.finished;
  return dds_write(impl_->st_writer, &s) == DDS_RETCODE_OK;
}

bool Bus::publish(const ResendRequestMessage& m) {
  gmmx_msg_dds__ResendRequest_ s{};
  s.requester_id = m.requester_id;
  s.robot_id = m.robot_id;
  s.keyframe_ids._buffer = const_cast<std::uint64_t*>(m.keyframe_ids.data());
  s.keyframe_ids._length = s.keyframe_ids._maximum = static_cast<std::uint32_t>(m.keyframe_ids.size());
  s.keyframe_ids._release = false;
  return dds_write(impl_->rq_writer, &s) == DDS_RETCODE_OK;
}

std::vector<KeyframeMessage> Bus::take_keyframes() {
  std::vector<KeyframeMessage> out;
  take_all<gmmx_msg_dds__Keyframe_>(impl_->kf_reader, [&](const gmmx_msg_dds__Keyframe_& s) {
    if (s.robot_id == self_) return;
    KeyframeMessage m;
    m.robot_id = s.robot_id;
    m.keyframe_id = s.keyframe_id;
    m.t_s = from_time(s.stamp);
    m.sensor_origin = from_point(s.sensor_origin);
    m.resend = s.resend;
    m.payload.assign(s.payload._buffer, s.payload._buffer + s.payload._length);
    out.push_back(std::move(m));
  });
  return out;
}

std::vector<RobotStateMessage> Bus::take_states() {
  std::vector<RobotStateMessage> out;
  take_all<gmmx_msg_dds__RobotState_>(impl_->st_reader, [&](const gmmx_msg_dds__RobotState_& s) {
    if (s.robot_id == self_) return;
    RobotStateMessage m;
    m.robot_id = s.robot_id;
    m.seq = s.seq;
    m.t_s = from_time(s.stamp);
    m.position = from_point(s.position);
    m.yaw_rad = s.yaw;
    m.has_goal = s.has_goal;
    m.goal = from_point(s.goal);
    for (std::uint32_t i = 0; i < s.path._length; ++i) m.path.push_back(from_point(s.path._buffer[i]));
    m.keyframes_published = s.keyframes_published;
    m.finished = s.finished;
    out.push_back(std::move(m));
  });
  return out;
}

std::vector<ResendRequestMessage> Bus::take_resend_requests() {
  std::vector<ResendRequestMessage> out;
  take_all<gmmx_msg_dds__ResendRequest_>(impl_->rq_reader, [&](const gmmx_msg_dds__ResendRequest_& s) {
    if (s.requester_id == self_) return;
    ResendRequestMessage m;
    m.requester_id = s.requester_id;
    m.robot_id = s.robot_id;
    m.keyframe_ids.assign(s.keyframe_ids._buffer, s.keyframe_ids._buffer + s.keyframe_ids._length);
    out.push_back(std::move(m));
  });
  return out;
}

void Bus::wait(double timeout_s) {
  const auto ns = static_cast<dds_duration_t>(std::max(0.0, timeout_s) * 1e9);
  dds_waitset_wait(impl_->waitset, nullptr, 0, ns);
}

int Bus::keyframe_readers() const {
  dds_publication_matched_status_t st{};
  if (dds_get_publication_matched_status(impl_->kf_writer, &st) < 0) return 0;
  return static_cast<int>(st.current_count);
}

std::string loopback_config(int max_participants) {
  return "<CycloneDDS><Domain><General><Interfaces><NetworkInterface address=\"127.0.0.1\"/></Interfaces>"
         "<AllowMulticast>false</AllowMulticast></General>"
         "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>" +
         std::to_string(max_participants) +
         "</MaxAutoParticipantIndex><Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>";
}

}  // namespace gmmx::team
