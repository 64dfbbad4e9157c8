// LZF, liblzf 3.x's format (PCD binary_compressed): see pipeline/io/lzf.h.
#include "pipeline/io/lzf.h"

#include <cstdint>
#include <vector>

#include "pipeline/io/cloud_codec.h"

namespace gmmx::io {

using detail::fail;

std::string lzf_decompress(const char* in, std::size_t in_size, std::size_t out_size, const std::string& name) {
  std::string out(out_size, '\0');
  const auto* ip = reinterpret_cast<const unsigned char*>(in);
  const auto* const in_end = ip + in_size;
  std::size_t op = 0;
  while (ip < in_end) {
    const unsigned ctrl = *ip++;
    if (ctrl < 32) {
      const std::size_t len = ctrl + 1;
      if (static_cast<std::size_t>(in_end - ip) < len) fail(name, "LZF data truncated inside a literal run");
      if (out_size - op < len) fail(name, "LZF data decompresses to more than the declared size");
      std::memcpy(out.data() + op, ip, len);
      ip += len;
      op += len;
    } else {
      std::size_t len = ctrl >> 5;
      std::size_t back = static_cast<std::size_t>(ctrl & 0x1f) << 8;
      if (len == 7) {
        if (ip >= in_end) fail(name, "LZF data truncated inside a back reference");
        len += *ip++;
      }
      if (ip >= in_end) fail(name, "LZF data truncated inside a back reference");
      back += *ip++;
      len += 2;
      if (back + 1 > op) fail(name, "LZF back reference points before the start of the output (corrupt data)");
      if (out_size - op < len) fail(name, "LZF data decompresses to more than the declared size");
      std::size_t ref = op - back - 1;
      for (std::size_t k = 0; k < len; ++k) out[op++] = out[ref++];  // byte by byte: may overlap
    }
  }
  if (op != out_size)
    fail(name, "LZF data decompresses to " + std::to_string(op) + " bytes, the header declares " + std::to_string(out_size));
  return out;
}

std::string lzf_compress(const std::string& in) {
  constexpr std::size_t kMaxOff = 1 << 13;  // 8192: 13 offset bits
  constexpr std::size_t kMaxLen = 264;      // 7 + 255 + 2
  constexpr int kHashBits = 14;
  std::vector<std::int64_t> table(std::size_t{1} << kHashBits, -1);
  const auto* p = reinterpret_cast<const unsigned char*>(in.data());
  const std::size_t n = in.size();
  std::string out;
  out.reserve(n + n / 32 + 16);
  auto flush_literals = [&](std::size_t from, std::size_t to) {
    while (from < to) {
      const std::size_t run = std::min<std::size_t>(32, to - from);
      out += static_cast<char>(run - 1);
      out.append(in, from, run);
      from += run;
    }
  };
  auto hash = [&](std::size_t i) {
    const std::uint32_t v = (std::uint32_t{p[i]} << 16) | (std::uint32_t{p[i + 1]} << 8) | p[i + 2];
    return static_cast<std::size_t>((v * 2654435761u) >> (32 - kHashBits));
  };
  std::size_t lit = 0, i = 0;
  while (i + 2 < n) {
    const std::size_t h = hash(i);
    const std::int64_t cand = table[h];
    table[h] = static_cast<std::int64_t>(i);
    if (cand >= 0 && i - static_cast<std::size_t>(cand) <= kMaxOff &&
        std::memcmp(p + cand, p + i, 3) == 0) {
      const std::size_t c = static_cast<std::size_t>(cand);
      std::size_t len = 3;
      const std::size_t max_len = std::min(kMaxLen, n - i);
      while (len < max_len && p[c + len] == p[i + len]) ++len;
      flush_literals(lit, i);
      const std::size_t off = i - c - 1;
      const std::size_t code = len - 2;
      if (code < 7) {
        out += static_cast<char>((code << 5) | (off >> 8));
      } else {
        out += static_cast<char>((7 << 5) | (off >> 8));
        out += static_cast<char>(code - 7);
      }
      out += static_cast<char>(off & 0xff);
      for (std::size_t k = i + 1; k < i + len && k + 2 < n; ++k) table[hash(k)] = static_cast<std::int64_t>(k);
      i += len;
      lit = i;
    } else {
      ++i;
    }
  }
  flush_literals(lit, n);
  return out;
}

}  // namespace gmmx::io
