#pragma once
// Shared by the link fuzz targets: an input made a well-formed frame, so the fuzzer reaches the
// payload decoders past the length and CRC checks.
#include <cstdint>
#include <cstring>
#include <vector>

#include "pipeline/map/link.h"

namespace gmmx::fuzz {

/// Writes the message's length (its size) into its header and its CRC32C into its last 4 bytes;
/// message holds at least link::kHeaderBytes + link::kCrcBytes bytes.
inline void seal_link(std::vector<std::uint8_t>& message) {
  const auto length = static_cast<std::uint32_t>(message.size());
  std::memcpy(message.data() + 8, &length, 4);
  const std::uint32_t crc = link::crc32c({message.data(), message.size() - 4});
  std::memcpy(message.data() + message.size() - 4, &crc, 4);
}

}  // namespace gmmx::fuzz
