#include "fallback/simd.h"

namespace gmmx::fallback::GMMX_FALLBACK_ISA {  // one variant per ISA level (fallback/dispatch.h)

std::string_view simd_isa() {
#if defined(__AVX512F__)
  return "avx512f";
#elif defined(__AVX2__) && defined(__FMA__)
  return "avx2+fma";
#elif defined(__AVX2__)
  return "avx2";
#elif defined(__SSE4_2__)
  return "sse4.2";
#elif defined(__SSE2__)
  return "sse2";
#else
  return "scalar";
#endif
}

int simd_float_lanes() {
#if defined(__AVX512F__)
  return 16;
#elif defined(__AVX__)
  return 8;
#elif defined(__SSE2__)
  return 4;
#else
  return 1;
#endif
}

}  // namespace gmmx::fallback::GMMX_FALLBACK_ISA
