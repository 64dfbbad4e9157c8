// Stream framing with resynchronisation, and the base station's map (link_stream.h).
#include "pipeline/map/link_stream.h"

#include <algorithm>
#include <cstring>

namespace gmmx::link {
namespace {

constexpr std::uint8_t kMagicBytes[4] = {0x47, 0x4D, 0x58, 0x4C};  // "GMXL"

/// Compacts the buffer once this many bytes before the read position are dead.
constexpr std::size_t kCompactBytes = std::size_t{1} << 20;

}  // namespace

void StreamReader::feed(std::span<const std::uint8_t> bytes) {
  if (finished_) throw std::logic_error("StreamReader::feed after finish");
  buffer_.insert(buffer_.end(), bytes.begin(), bytes.end());
}

void StreamReader::finish() { finished_ = true; }

void StreamReader::compact() {
  if (pos_ < kCompactBytes) return;
  buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(pos_));
  base_ += pos_;
  pos_ = 0;
}

void StreamReader::skip_to_next_magic(std::size_t from, LinkError::Code code, const std::string& what) {
  const auto start = buffer_.begin() + static_cast<std::ptrdiff_t>(from);
  const auto hit = std::search(start, buffer_.end(), std::begin(kMagicBytes), std::end(kMagicBytes));
  // Without a magic, keep the last 3 bytes: they may be the start of one still arriving.
  std::size_t next = static_cast<std::size_t>(hit - buffer_.begin());
  if (hit == buffer_.end() && !finished_) next = std::max(from, buffer_.size() >= 3 ? buffer_.size() - 3 : std::size_t{0});
  const std::uint64_t offset = base_ + pos_;
  const std::uint64_t skipped = next - pos_;
  if (!errors_.empty() && errors_.back().offset + errors_.back().skipped == offset && code == LinkError::Code::BadMagic) {
    errors_.back().skipped += skipped;  // garbage right after an error is part of it: one stretch, one error
  } else {
    errors_.push_back({offset, skipped, code, what});
  }
  pos_ = next;
}

std::optional<Received> StreamReader::next() {
  for (;;) {
    compact();
    const std::size_t avail = buffer_.size() - pos_;
    if (avail == 0) return std::nullopt;
    const std::span<const std::uint8_t> rest(buffer_.data() + pos_, avail);
    if (avail < kHeaderBytes) {
      if (!finished_) return std::nullopt;
      if (!errors_.empty() && errors_.back().offset + errors_.back().skipped == base_ + pos_) {
        errors_.back().skipped += avail;  // the tail kept back while waiting for a magic
        pos_ = buffer_.size();
      } else {
        skip_to_next_magic(pos_ + 1, LinkError::Code::Truncated, "stream ends inside a message header");
      }
      continue;
    }
    Header h;
    try {
      h = peek_header(rest);
    } catch (const LinkError& e) {
      skip_to_next_magic(pos_ + 1, e.code(), e.what());
      continue;
    }
    if (avail < h.length) {
      if (!finished_) return std::nullopt;
      skip_to_next_magic(pos_ + 1, LinkError::Code::Truncated,
                         "stream ends " + std::to_string(h.length - avail) + " bytes before the end of the message");
      continue;
    }
    const auto bytes = rest.first(h.length);
    try {
      Received r;
      r.message = decode(bytes);
      r.offset = base_ + pos_;
      r.header = h;
      r.bytes.assign(bytes.begin(), bytes.end());
      pos_ += h.length;
      return r;
    } catch (const LinkError& e) {
      skip_to_next_magic(pos_ + 1, e.code(), e.what());
    }
  }
}

void BaseStation::receive(const Received& r) {
  auto& c = counts_[{r.header.kind, r.header.version}];
  ++c.messages;
  c.bytes += r.bytes.size();
  if (const auto* k = std::get_if<Keyframe>(&r.message)) {
    c.occupied_components += k->occupied.size();
    c.free_components += k->free.size();
    if (!ids_.insert(k->id).second) {
      ++duplicates_;
      return;
    }
    newest_t_ = std::max(newest_t_, k->t);
    map_.add(*k);
  }
}

}  // namespace gmmx::link
