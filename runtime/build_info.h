#pragma once
// What this build of gmmx is: version, source revision, build type, the ISA it was compiled for,
// the CPU fallback's ISA levels and the one chosen at run time, and whether the OpenCL backend is
// compiled in (`gmmx --version`, Python gmmx.build_info()).
#include <string>
#include <string_view>

namespace gmmx::rt {

struct BuildInfo {
  std::string_view version;       ///< project version, "MAJOR.MINOR.PATCH"
  std::string_view git_describe;  ///< `git describe --always --dirty --tags` at build time, or "unknown"
  std::string_view build_type;    ///< CMAKE_BUILD_TYPE ("Release", "Debug", ...)
  std::string_view arch;          ///< what all but the fallback is compiled for: "native" or "x86-64-v2"
  std::string compiled_isas;      ///< the fallback's ISA levels (cmake/GmmxIsa.cmake), e.g. "baseline avx2 avx512"
  std::string active_isa;         ///< the level the fallback runs here (fallback/dispatch.h): GMMX_ISA or the best supported
  std::string active_simd;        ///< that level's vector ISA: "avx512f", "avx2+fma", "sse4.2", ...
  bool native = false;            ///< built with GMMX_NATIVE (-march=native): runs only on CPUs like the build machine's
  bool opencl = false;            ///< the OpenCL backend is compiled in (GMMX_WITH_OPENCL)
};
/// Built on first use; throws std::invalid_argument (naming GMMX_ISA) when GMMX_ISA is invalid here.
const BuildInfo& build_info();

namespace detail {
extern const char* const kVersion;      // generated at build time (cmake/GmmxBuildInfoScript.cmake)
extern const char* const kGitDescribe;
}  // namespace detail

/// The vector extensions this CPU offers among those gmmx can use, e.g. "avx512f avx2 fma sse4.2".
std::string cpu_features();

/// Several lines (no final newline) for `gmmx --version`: the build info, this CPU's features and the OpenCL devices
/// found (or why there are none).
std::string describe_build();

}  // namespace gmmx::rt
