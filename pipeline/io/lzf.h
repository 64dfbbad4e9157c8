#pragma once
// LZF, the format of liblzf 3.x that PCD's binary_compressed uses:
//   control byte c < 32:  literal run of c + 1 bytes follows
//   otherwise:            back reference; len = c >> 5 (7 means "add the next byte"), offset high bits
//                         c & 31, then the offset low byte; copies len + 2 bytes from
//                         out - offset - 1 (which may overlap the bytes being written).

#include <cstddef>
#include <string>

namespace gmmx::io {

std::string lzf_compress(const std::string& in);
/// Throws FormatError (with `name` in the message) on any out-of-bounds back reference, truncated
/// run or a size other than out_size.
std::string lzf_decompress(const char* in, std::size_t in_size, std::size_t out_size, const std::string& name);

}  // namespace gmmx::io
