// Link format v2 keyframe messages (pipeline/map/link.h): the input as given and re-sealed (version
// 2, kind keyframe, length and CRC fixed up) so mutations reach the range-coded component stream.
// Whatever decodes must be a valid GMM (the decoder's checks) whose re-encoding with the message's
// own quantisation decodes again, to the same id, pose and supports; when that re-encoding decodes
// to the same components (the codes were the encoder's fixpoint, as every encoder-written message's
// are), re-encoding is byte-stable. Codes that are not a fixpoint (a fuzzer writes them; an encoder
// does not) decode to a valid GMM whose re-encoding holds the encoder's codes for it instead.
#include <cstring>
#include <vector>

#include "pipeline/map/link.h"
#include "tests/fuzz/fuzz_common.h"
#include "tests/fuzz/fuzz_link_seal.h"

namespace {

bool same(const gmmx::Gmm& a, const gmmx::Gmm& b) {
  // memcmp of an empty vector's data() (null) is undefined: compare only when there is something.
  return a.support == b.support && a.components.size() == b.components.size() &&
         (a.components.empty() ||
          std::memcmp(a.components.data(), b.components.data(), a.components.size() * sizeof(gmmx::GaussianComponent)) == 0);
}

void decode_and_reencode(std::span<const std::uint8_t> bytes) {
  using namespace gmmx;
  try {
    const Keyframe k = link::decode_keyframe(bytes);
    if (link::peek_header(bytes).version != link::kVersion2) return;
    const auto coding = link::keyframe_coding(bytes);
    const auto again = link::encode_keyframe_v2(k, coding);
    const Keyframe k2 = link::decode_keyframe(again);
    fuzz::require(k2.id == k.id && k2.T_W_S.matrix() == k.T_W_S.matrix() && k2.occupied.support == k.occupied.support &&
                      k2.free.support == k.free.support && k2.occupied.size() <= k.occupied.size() &&
                      k2.free.size() <= k.free.size(),
                  "a decoded v2 keyframe re-encodes to a message that decodes to its id, pose and supports");
    if (same(k2.occupied, k.occupied) && same(k2.free, k.free))
      fuzz::require(link::encode_keyframe_v2(k2, coding) == again, "re-encoding a fixpoint is stable");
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
    gmmx::fuzz::seal_link(sealed);
    decode_and_reencode(sealed);
  }
  return 0;
}
