// bzip2 input (".bz2" files): decompression of one or more streams, bounded by the input limit.
// The target lowers max_bytes to 1 MiB (16 of the decoder's 64 KiB output chunks), so no input can
// make one execution grow its output to the default 256 MiB; every path stays reachable: multi-chunk
// and multi-stream output below the cap, the cap itself, truncated and corrupt streams. The seeds
// use 100 kB blocks (make_corpus.py says why).
#include "pipeline/io/input_limits.h"
#include "pipeline/io/point_cloud_io.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  gmmx::io::InputLimits limits = gmmx::io::input_limits();
  limits.max_bytes = std::size_t{1} << 20;
  gmmx::io::set_input_limits(limits);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace gmmx;
  try {
    const std::string out = io::bzip2_decompress(fuzz::bytes(data, size), "fuzz");
    fuzz::require(out.size() <= io::input_limits().max_bytes, "decompressed size within max_bytes");
  } catch (const io::FormatError&) {
  }
  return 0;
}
