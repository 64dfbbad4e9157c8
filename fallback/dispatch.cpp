// The fallback's entry points, each forwarded to the ISA variant chosen at run time (fallback/dispatch.h).
// Compiled once, with the main flags of the build (cmake/GmmxIsa.cmake).
#include "fallback/dispatch.h"

#include <array>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <utility>

// GMMX_FALLBACK_ISA_LEVELS(X): X(level) for every compiled level (cmake/GmmxIsa.cmake generates it).
#include "fallback/isa_levels.h"

namespace gmmx::fallback {

// Each variant's entry points, declared with the public ones' types, and its table.
#define GMMX_FALLBACK_DECLARE(name) decltype(::gmmx::fallback::name) name;
#define GMMX_FALLBACK_ADDRESS(name) &name,
#define GMMX_FALLBACK_VARIANT(level)                                   \
  namespace isa_##level {                                              \
  GMMX_FALLBACK_ENTRY_POINTS(GMMX_FALLBACK_DECLARE)                    \
  constexpr Kernels kernels{GMMX_FALLBACK_ENTRY_POINTS(GMMX_FALLBACK_ADDRESS)}; \
  }
GMMX_FALLBACK_ISA_LEVELS(GMMX_FALLBACK_VARIANT)
#undef GMMX_FALLBACK_VARIANT
#undef GMMX_FALLBACK_ADDRESS
#undef GMMX_FALLBACK_DECLARE

namespace {

struct Variant {
  std::string_view name;
  const Kernels* kernels;
};

#define GMMX_FALLBACK_ENTRY(level) Variant{#level, &isa_##level::kernels},
constexpr Variant kVariants[] = {GMMX_FALLBACK_ISA_LEVELS(GMMX_FALLBACK_ENTRY)};
#undef GMMX_FALLBACK_ENTRY

constexpr std::array<std::string_view, 4> kLevels{"baseline", "avx2", "avx512", "native"};

std::string_view march_of(std::string_view level) {
  if (level == "baseline") return "x86-64-v2";
  if (level == "avx2") return "x86-64-v3";
  if (level == "avx512") return "x86-64-v4";
  return "native";
}

/// Whether this CPU (and its OS, for the AVX register state) can run code compiled for level.
/// A native variant runs wherever the rest of its build does.
bool cpu_supports(std::string_view level) {
#if defined(__x86_64__)
  __builtin_cpu_init();
#if defined(__clang__)
  // Clang's __builtin_cpu_supports knows features, not x86-64 levels: their defining members.
  if (level == "baseline") return __builtin_cpu_supports("sse4.2") && __builtin_cpu_supports("popcnt");
  if (level == "avx2")
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && __builtin_cpu_supports("bmi2") &&
           __builtin_cpu_supports("f16c") && __builtin_cpu_supports("movbe");
  if (level == "avx512")
    return cpu_supports("avx2") && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
           __builtin_cpu_supports("avx512cd") && __builtin_cpu_supports("avx512dq") &&
           __builtin_cpu_supports("avx512vl");
#else
  if (level == "baseline") return __builtin_cpu_supports("x86-64-v2");
  if (level == "avx2") return __builtin_cpu_supports("x86-64-v3");
  if (level == "avx512") return __builtin_cpu_supports("x86-64-v4");
#endif
#endif
  return level == "native";
}

std::string compiled_names() {
  std::string s;
  for (const Variant& v : kVariants) s += (s.empty() ? "" : ", ") + std::string(v.name);
  return s;
}

const Variant* find(std::string_view level) {
  for (const Variant& v : kVariants)
    if (v.name == level) return &v;
  return nullptr;
}

/// The variant for `level`, or why it cannot run; `what` names where the level came from.
const Variant& checked(std::string_view level, const std::string& what) {
  bool known = false;
  for (std::string_view l : kLevels) known = known || l == level;
  if (!known)
    throw std::invalid_argument(what + ": not an ISA level (one of baseline, avx2, avx512, native, or auto)");
  const Variant* v = find(level);
  if (v == nullptr) throw std::invalid_argument(what + ": not compiled in this build (compiled: " + compiled_names() + ")");
  if (!cpu_supports(level))
    throw std::invalid_argument(what + ": this CPU does not support " + std::string(march_of(level)) +
                                " (compiled: " + compiled_names() + ")");
  return *v;
}

const Variant& select() {
  const char* env = std::getenv("GMMX_ISA");
  if (env != nullptr && *env != '\0' && std::string_view(env) != "auto")
    return checked(env, "GMMX_ISA=" + std::string(env));
  if (const Variant* v = find("native")) return *v;
  for (std::string_view level : {"avx512", "avx2", "baseline"})
    if (const Variant* v = find(level); v != nullptr && cpu_supports(level)) return *v;
  throw std::invalid_argument("gmmx: this CPU supports none of the compiled ISA levels (" + compiled_names() +
                              "); it needs at least x86-64-v2");
}

/// Chosen on the first call; a throwing choice (a bad GMMX_ISA) throws again on every call.
const Variant& active() {
  static const Variant& chosen = select();
  return chosen;
}

IsaLevel describe(const Variant& v) {
  IsaLevel l{v.name, march_of(v.name), cpu_supports(v.name), {}, 0};
  if (l.supported) {  // the variant's own code runs only on a CPU that has its instructions
    l.simd = v.kernels->simd_isa();
    l.float_lanes = v.kernels->simd_float_lanes();
  }
  return l;
}

}  // namespace

std::vector<IsaLevel> compiled_isas() {
  std::vector<IsaLevel> out;
  for (const Variant& v : kVariants) out.push_back(describe(v));
  return out;
}

IsaLevel active_isa() { return describe(active()); }

const Kernels& isa_kernels(std::string_view level) {
  return *checked(level, "isa_kernels(\"" + std::string(level) + "\")").kernels;
}

// The public entry points (fallback/*.h), through the chosen variant's table.
void em_step(const EmStepArgs& args) { active().kernels->em_step(args); }
std::size_t em_window_scratch_size(const rt::EmWindow& w) { return active().kernels->em_window_scratch_size(w); }
void em_step_window(const EmStepArgs& args, std::uint32_t window, std::span<double> scratch, bool parallel_chunks) {
  active().kernels->em_step_window(args, window, scratch, parallel_chunks);
}
rt::KMeansMoments kmeans(const float* xyz, std::size_t n, std::size_t components, std::span<const double> uniforms,
                         int lloyd_iterations, double nk_epsilon) {
  return active().kernels->kmeans(xyz, n, components, uniforms, lloyd_iterations, nk_epsilon);
}
void gmm_sample(const rt::SampleBatch& batch, std::span<float> out) { active().kernels->gmm_sample(batch, out); }
void sample_component_range(const rt::SampleBatch& batch, std::size_t m, std::uint32_t j0, std::uint32_t j1, float* out) {
  active().kernels->sample_component_range(batch, m, j0, j1, out);
}
void raytrace_mark(const rt::RayBatch& batch, std::span<const std::uint32_t> group_begin, const rt::GridSpec& grid,
                   std::span<const rt::CellBox> boxes, float max_range_m, std::vector<std::uint32_t>& marks) {
  active().kernels->raytrace_mark(batch, group_begin, grid, boxes, max_range_m, marks);
}
void raytrace_mark_samples(const rt::SampleRays& rays, const rt::GridSpec& grid, std::span<const rt::CellBox> boxes,
                           float max_range_m, std::vector<std::uint32_t>& marks) {
  active().kernels->raytrace_mark_samples(rays, grid, boxes, max_range_m, marks);
}
void raytrace_mark_samples_stopping(const rt::SampleRays& rays, const rt::GridSpec& grid, float max_range_m,
                                    std::vector<std::uint32_t> barrier, std::span<const std::uint32_t> target,
                                    std::vector<std::uint32_t>& marks) {
  active().kernels->raytrace_mark_samples_stopping(rays, grid, max_range_m, std::move(barrier), target, marks);
}
rt::RaytraceStats raytrace_apply(std::span<const std::uint32_t> marks, const rt::GridSpec& grid, rt::RayGridArrays arrays,
                                 const rt::LogOddsParams& params) {
  return active().kernels->raytrace_apply(marks, grid, arrays, params);
}
void csqmi_beams(const rt::CsqmiGrid& grid, std::span<const float> endpoints, std::span<const float> beams, int n_steps,
                 float delta, float r_max, float inv_4s2, int band, const std::vector<float>& kern, float certain_free_lo,
                 float certain_occ_lo, std::span<float> out) {
  active().kernels->csqmi_beams(grid, endpoints, beams, n_steps, delta, r_max, inv_4s2, band, kern, certain_free_lo,
                                certain_occ_lo, out);
}
void ray_box(const rt::RayBoxBatch& batch, std::span<const std::uint32_t> origin_of, std::span<std::uint32_t> masks) {
  active().kernels->ray_box(batch, origin_of, masks);
}
std::string_view simd_isa() { return active().kernels->simd_isa(); }
int simd_float_lanes() { return active().kernels->simd_float_lanes(); }

}  // namespace gmmx::fallback
