// LZF decompression (PCD binary_compressed): the first 2 bytes are the declared output size (up to
// 64 KiB), the rest the data. What decompresses must compress and decompress back to itself.
#include "pipeline/io/input_limits.h"
#include "pipeline/io/lzf.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace gmmx;
  if (size < 2) return 0;
  const std::size_t out_size = std::size_t{data[0]} | (std::size_t{data[1]} << 8);
  try {
    const std::string out = io::lzf_decompress(reinterpret_cast<const char*>(data) + 2, size - 2, out_size, "fuzz");
    const std::string c = io::lzf_compress(out);
    fuzz::require(io::lzf_decompress(c.data(), c.size(), out.size(), "fuzz") == out, "LZF round trip");
  } catch (const io::FormatError&) {
  }
  return 0;
}
