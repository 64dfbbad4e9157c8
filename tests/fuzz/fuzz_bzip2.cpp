// bzip2 input (".bz2" files): decompression of one or more streams, bounded by the input limit.
#include "pipeline/io/point_cloud_io.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace gmmx;
  try {
    const std::string out = io::bzip2_decompress(fuzz::bytes(data, size), "fuzz");
    fuzz::require(out.size() <= io::input_limits().max_bytes, "decompressed size within max_bytes");
  } catch (const io::FormatError&) {
  }
  return 0;
}
