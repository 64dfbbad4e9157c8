#include "runtime/build_info.h"

#include "fallback/simd.h"
#include "runtime/runtime.h"

namespace gmmx::rt {
const BuildInfo& build_info() {
  static const BuildInfo info{detail::kVersion, detail::kGitDescribe, GMMX_BUILD_TYPE, fallback::simd_isa(),
                              GMMX_NATIVE_BUILD != 0,
#ifdef GMMX_HAVE_OPENCL
                              true
#else
                              false
#endif
  };
  return info;
}

std::string cpu_features() {
  std::string out;
  auto add = [&out](bool has, const char* name) {
    if (!has) return;
    if (!out.empty()) out += ' ';
    out += name;
  };
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  add(__builtin_cpu_supports("avx512f"), "avx512f");
  add(__builtin_cpu_supports("avx2"), "avx2");
  add(__builtin_cpu_supports("fma"), "fma");
  add(__builtin_cpu_supports("sse4.2"), "sse4.2");
#endif
  return out.empty() ? "none known" : out;
}

std::string describe_build() {
  const BuildInfo& b = build_info();
  std::string s = "gmmx " + std::string(b.version) + " (" + std::string(b.git_describe) + ")\n";
  s += "build: " + std::string(b.build_type) + ", fallback ISA " + std::string(b.compiled_isa) +
       (b.native ? " (-march=native)" : " (portable)") + "\n";
  s += "cpu: " + cpu_features() + "\n";
  if (!b.opencl) return s + "opencl: not compiled in (GMMX_WITH_OPENCL=OFF)";
  std::string error;
  const auto devices = list_opencl_devices(&error);
  s += "opencl: compiled in, " + std::to_string(devices.size()) + (devices.size() == 1 ? " device" : " devices");
  if (devices.empty() && !error.empty()) s += " (" + error + ")";
  for (const auto& d : devices) s += "\n  " + std::to_string(d.index) + ": " + d.name + " [" + d.platform + "]";
  return s;
}

}  // namespace gmmx::rt
