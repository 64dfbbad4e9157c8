// The link-rate model (link_rate.h).
#include "pipeline/map/link_rate.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gmmx::link {

LinkQueue::LinkQueue(double rate_bps) : rate_bps_(rate_bps) {
  if (!(std::isfinite(rate_bps) && rate_bps >= 0.0))
    throw std::invalid_argument("link rate " + std::to_string(rate_bps) + " bit/s must be >= 0 and finite (0: unlimited)");
}

std::uint64_t LinkQueue::push(MessageKind kind, std::uint64_t id, double t_s, std::vector<std::uint8_t> bytes) {
  if (!std::isfinite(t_s) || t_s < last_push_t_)
    throw std::invalid_argument("LinkQueue::push: time " + std::to_string(t_s) + " s is before the previous message's");
  last_push_t_ = t_s;
  queued_bytes_ += bytes.size();
  waiting_.push_back({pushed_, kind, id, t_s, 0.0, std::move(bytes)});
  return pushed_++;
}

void LinkQueue::start_next() {
  // The link picks at the moment it is free, among the messages waiting by then (or, if none, the
  // first to arrive after): keyframes first, then the oldest; pushes are in time order.
  const double pick_t = std::max(free_t_, waiting_.front().sent_t);
  auto best = waiting_.end();
  for (auto it = waiting_.begin(); it != waiting_.end() && it->sent_t <= pick_t; ++it) {
    if (best == waiting_.end()) best = it;
    else if (it->kind == MessageKind::Keyframe && best->kind != MessageKind::Keyframe) best = it;
  }
  in_flight_ = std::move(*best);
  waiting_.erase(best);
  const double seconds = rate_bps_ > 0.0 ? 8.0 * static_cast<double>(in_flight_->bytes.size()) / rate_bps_ : 0.0;
  in_flight_->delivered_t = pick_t + seconds;
}

std::vector<QueuedMessage> LinkQueue::advance(double t_s) {
  std::vector<QueuedMessage> out;
  for (;;) {
    if (!in_flight_ && !waiting_.empty()) start_next();
    if (!in_flight_ || in_flight_->delivered_t > t_s) break;
    free_t_ = in_flight_->delivered_t;
    queued_bytes_ -= in_flight_->bytes.size();
    out.push_back(std::move(*in_flight_));
    in_flight_.reset();
  }
  return out;
}

}  // namespace gmmx::link
