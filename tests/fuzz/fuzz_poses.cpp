// Pose files (pipeline/sim/file_source.h): KITTI or TUM, detected from the first line.
#include "pipeline/sim/file_source.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace gmmx;
  try {
    const auto poses = sim::parse_poses(fuzz::bytes(data, size), "fuzz");
    for (const auto& p : poses) fuzz::require(p.T_W_S.matrix().allFinite(), "finite poses");
  } catch (const io::FormatError&) {
  }
  return 0;
}
