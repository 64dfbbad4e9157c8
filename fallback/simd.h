#pragma once
// What the CPU fallback was compiled for: the vector ISA the compiler may use inside its loops.
#include <string_view>

namespace gmmx::fallback {
/// "avx512f", "avx2+fma", "sse4.2", "sse2" or "scalar", from the compiler's target macros.
std::string_view simd_isa();
/// float32 lanes per vector register for simd_isa().
int simd_float_lanes();
}  // namespace gmmx::fallback
