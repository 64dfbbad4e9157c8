#pragma once
// The link-rate model: a link of R bit/s as a queue. Messages wait in the queue from the time they
// are sent; whenever the link is free it starts the next one (keyframes before other kinds, oldest
// first among the messages already waiting), which arrives 8 * bytes / R seconds later. One message
// at a time, never preempted. R = 0 stands for an unlimited link: every message arrives when sent.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <optional>
#include <vector>

#include "pipeline/map/link.h"

namespace gmmx::link {

struct QueuedMessage {
  std::uint64_t sequence = 0;  ///< 0, 1, 2, ... in push order
  MessageKind kind = MessageKind::Keyframe;
  std::uint64_t id = 0;
  double sent_t = 0.0;       ///< s, when it entered the queue
  double delivered_t = 0.0;  ///< s, when its last bit arrived (set on delivery)
  std::vector<std::uint8_t> bytes;
};

class LinkQueue {
 public:
  /// rate_bps >= 0 and finite (0: unlimited); throws std::invalid_argument otherwise.
  explicit LinkQueue(double rate_bps = 0.0);

  /// Queues a message sent at t_s (not before the previous push's time; std::invalid_argument).
  /// Returns its sequence number.
  std::uint64_t push(MessageKind kind, std::uint64_t id, double t_s, std::vector<std::uint8_t> bytes);
  /// Runs the link up to t_s: the messages whose last bit arrived by then, in arrival order.
  std::vector<QueuedMessage> advance(double t_s);

  double rate_bps() const { return rate_bps_; }
  /// Bytes not yet delivered at the last advance (the message in flight counted in full).
  std::uint64_t queued_bytes() const { return queued_bytes_; }
  std::size_t queued_messages() const { return waiting_.size() + (in_flight_ ? 1 : 0); }

 private:
  void start_next();

  double rate_bps_;
  std::deque<QueuedMessage> waiting_;
  std::optional<QueuedMessage> in_flight_;
  double free_t_ = 0.0;  ///< when the link finished its last message
  double last_push_t_ = 0.0;
  std::uint64_t pushed_ = 0;
  std::uint64_t queued_bytes_ = 0;
};

}  // namespace gmmx::link
