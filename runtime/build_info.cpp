#include "runtime/build_info.h"

#include <cstdlib>

#include "fallback/dispatch.h"
#include "runtime/runtime.h"

namespace gmmx::rt {
namespace {
BuildInfo make_build_info() {
  BuildInfo b{detail::kVersion, detail::kGitDescribe, GMMX_BUILD_TYPE, GMMX_NATIVE_BUILD != 0 ? "native" : "x86-64-v2",
              {}, {}, {}, GMMX_NATIVE_BUILD != 0,
#ifdef GMMX_HAVE_OPENCL
              true
#else
              false
#endif
  };
  for (const fallback::IsaLevel& l : fallback::compiled_isas()) {
    if (!b.compiled_isas.empty()) b.compiled_isas += ' ';
    b.compiled_isas += l.name;  // appended, not concatenated: GCC 12 warns falsely (-Wrestrict) on "" + string
  }
  const fallback::IsaLevel active = fallback::active_isa();
  b.active_isa = active.name;
  b.active_simd = active.simd;
  return b;
}
}  // namespace

const BuildInfo& build_info() {
  static const BuildInfo info = make_build_info();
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
  s += "build: " + std::string(b.build_type) + ", " + (b.native ? "-march=native" : "portable (x86-64-v2)") + "\n";
  // The fallback's level, chosen at run time, and every compiled one with what it needs.
  const fallback::IsaLevel active = fallback::active_isa();
  s += "fallback ISA " + b.active_isa + " (" + std::string(active.march) + ", " + b.active_simd + ", " +
       std::to_string(active.float_lanes) + " float lanes), chosen at run time";
  const char* env = std::getenv("GMMX_ISA");
  if (env != nullptr && *env != '\0') s += " by GMMX_ISA=" + std::string(env);
  s += "\ncompiled ISA levels:";
  for (const fallback::IsaLevel& l : fallback::compiled_isas())
    s.append(" ").append(l.name).append(" (").append(l.march).append(l.supported ? ")" : ", not on this CPU)");
  s += "\n";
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
