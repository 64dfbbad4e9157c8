// Keyframe JSON (pipeline/mapping/gmm_json.h): a keyframe that reads must write and read back.
#include "pipeline/mapping/gmm_json.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace gmmx;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(data, data + size);
  } catch (const nlohmann::json::exception&) {
    return 0;
  }
  try {
    const Keyframe k = mapping::keyframe_from_json(j);
    const Keyframe back = mapping::keyframe_from_json(mapping::keyframe_to_json(k));
    fuzz::require(back.occupied.size() == k.occupied.size() && back.free.size() == k.free.size(), "JSON round trip");
  } catch (const mapping::GmmJsonError&) {
  }
  return 0;
}
