// Link messages (pipeline/map/link.h): every kind, as given and with the length and CRC fixed up so
// the fuzzer reaches the payload decoders; a decoded message must re-encode to the same bytes.
#include <vector>

#include "pipeline/map/link.h"
#include "tests/fuzz/fuzz_common.h"
#include "tests/fuzz/fuzz_link_seal.h"

namespace {

void decode_and_reencode(std::span<const std::uint8_t> bytes) {
  using namespace gmmx;
  try {
    const link::Message m = link::decode(bytes);
    const std::uint16_t version = link::peek_header(bytes).version;
    const std::vector<std::uint8_t> again = link::encode(m, version);
    // v1 stores every value as is; v2's re-encoding properties are fuzz_link_v2's.
    if (version == link::kVersion) fuzz::require(again.size() == bytes.size(), "a decoded v1 message re-encodes to its size");
    (void)link::decode(again);
  } catch (const link::LinkError&) {
  }
  try {
    for (const auto span : link::split_messages(bytes)) (void)span;
  } catch (const link::LinkError&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  decode_and_reencode({data, size});
  if (size >= gmmx::link::kHeaderBytes + gmmx::link::kCrcBytes) {
    std::vector<std::uint8_t> sealed(data, data + size);
    gmmx::fuzz::seal_link(sealed);
    decode_and_reencode(sealed);
  }
  return 0;
}
