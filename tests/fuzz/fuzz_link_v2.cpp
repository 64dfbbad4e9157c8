// Link format v2 keyframe messages (pipeline/map/link.h): the input as given and re-sealed (version
// 2, kind keyframe, length and CRC fixed up) so mutations reach the range-coded component stream.
// Whatever decodes must be a valid GMM (the decoder's checks) whose re-encoding with the message's
// own quantisation decodes to the same keyframe and re-encodes to the same bytes.
#include <cstring>
#include <vector>

#include "pipeline/map/link.h"
#include "tests/fuzz/fuzz_common.h"

namespace {

bool same(const gmmx::Gmm& a, const gmmx::Gmm& b) {
  return a.support == b.support && a.components.size() == b.components.size() &&
         std::memcmp(a.components.data(), b.components.data(), a.components.size() * sizeof(gmmx::GaussianComponent)) == 0;
}

void decode_and_reencode(std::span<const std::uint8_t> bytes) {
  using namespace gmmx;
  try {
    const Keyframe k = link::decode_keyframe(bytes);
    if (link::peek_header(bytes).version != link::kVersion2) return;
    const auto coding = link::keyframe_coding(bytes);
    const auto again = link::encode_keyframe_v2(k, coding);
    const Keyframe k2 = link::decode_keyframe(again);
    fuzz::require(k2.id == k.id && same(k2.occupied, k.occupied) && same(k2.free, k.free),
                  "a decoded v2 keyframe re-encodes to a message that decodes to it");
    fuzz::require(link::encode_keyframe_v2(k2, coding) == again, "re-encoding is stable");
  } catch (const gmmx::link::LinkError&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  decode_and_reencode({data, size});
  if (size >= gmmx::link::kHeaderBytes + gmmx::link::kCrcBytes) {
    std::vector<std::uint8_t> sealed(data, data + size);
    const std::uint16_t version = gmmx::link::kVersion2, kind = 1;
    std::memcpy(sealed.data() + 4, &version, 2);
    std::memcpy(sealed.data() + 6, &kind, 2);
    const auto length = static_cast<std::uint32_t>(size);
    std::memcpy(sealed.data() + 8, &length, 4);
    const std::uint32_t crc = gmmx::link::crc32c({sealed.data(), size - 4});
    std::memcpy(sealed.data() + size - 4, &crc, 4);
    decode_and_reencode(sealed);
  }
  return 0;
}
