#pragma once
// The receiving end of the link: framing a byte stream of link messages (v1 and v2) as it arrives
// (a file, stdin, a FIFO a running exploration writes), skipping corrupt data to the next message,
// and the base station's map built from what arrived.
//
// Framing: at the current offset a message is taken if its 12-byte header is valid (peek_header)
// and, once its declared length has arrived, it decodes (CRC and content). Otherwise the reader
// records the error with its offset and resumes at the next "GMXL" magic after that offset, so one
// corrupt message costs only itself. A corrupted length field makes the reader wait for that many
// bytes (at most kMaxMessageBytes) before it can tell; at the end of the stream a message still
// incomplete is reported as truncated and the bytes after its start are searched for messages.

#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "pipeline/map/gmm_map.h"
#include "pipeline/map/link.h"

namespace gmmx::link {

/// One message taken from a stream.
struct Received {
  std::uint64_t offset = 0;  ///< byte offset of its first byte in the stream
  Header header;
  Message message;
  std::vector<std::uint8_t> bytes;
};

/// A stretch of the stream that was not a valid message.
struct StreamError {
  std::uint64_t offset = 0;   ///< where the bad message (or the unframable bytes) began
  std::uint64_t skipped = 0;  ///< bytes skipped until the next message candidate
  LinkError::Code code = LinkError::Code::Truncated;
  std::string what;
};

class StreamReader {
 public:
  /// Appends bytes that arrived.
  void feed(std::span<const std::uint8_t> bytes);
  /// The next complete, valid message, or nullopt when more bytes are needed. Errors met on the way
  /// are appended to errors().
  std::optional<Received> next();
  /// End of stream: what is left is framed as far as it goes (remaining messages are returned by
  /// next() afterwards); an incomplete message is a Truncated error.
  void finish();

  const std::vector<StreamError>& errors() const { return errors_; }
  std::uint64_t bytes_fed() const { return base_ + buffer_.size(); }

 private:
  void skip_to_next_magic(std::size_t from, LinkError::Code code, const std::string& what);
  void compact();

  std::vector<std::uint8_t> buffer_;
  std::size_t pos_ = 0;     ///< next unread byte in buffer_
  std::uint64_t base_ = 0;  ///< stream offset of buffer_[0]
  bool finished_ = false;
  std::vector<StreamError> errors_;
};

/// The base station: the map rebuilt from received keyframes, and what arrived, by kind and version.
class BaseStation {
 public:
  struct Count {
    std::uint64_t messages = 0;
    std::uint64_t bytes = 0;
    std::uint64_t occupied_components = 0;
    std::uint64_t free_components = 0;
  };

  /// Adds a received message (keyframes enter the map; a keyframe id already present is counted in
  /// duplicate_keyframes() and not added again).
  void receive(const Received& r);

  const GmmMap& map() const { return map_; }
  /// Counts per (kind, version).
  const std::map<std::pair<MessageKind, std::uint16_t>, Count>& counts() const { return counts_; }
  std::uint64_t duplicate_keyframes() const { return duplicates_; }
  /// Time (sender's clock) of the newest keyframe received; negative before any.
  double newest_keyframe_t() const { return newest_t_; }

 private:
  GmmMap map_;
  std::set<std::uint64_t> ids_;
  std::map<std::pair<MessageKind, std::uint16_t>, Count> counts_;
  std::uint64_t duplicates_ = 0;
  double newest_t_ = -1.0;
};

}  // namespace gmmx::link
