#pragma once
// Run-time choice of the CPU fallback's ISA variant. cmake/GmmxIsa.cmake compiles every
// fallback/*.cpp once per ISA level (GMMX_FALLBACK_ISAS), each into namespace
// gmmx::fallback::isa_<level> (the `namespace gmmx::fallback::GMMX_FALLBACK_ISA` of each file);
// fallback/dispatch.cpp defines the gmmx::fallback:: entry points the headers declare, each a call
// through the table of the variant chosen once, on first use.
//
// A new entry point (a function of a fallback header that runtime/ calls) goes into
// GMMX_FALLBACK_ENTRY_POINTS below and gets its one-line forwarder in fallback/dispatch.cpp; a new
// fallback/*.cpp needs nothing else (the build compiles every file of the directory per level).
#include <string_view>
#include <vector>

#include "fallback/csqmi.h"
#include "fallback/em_step.h"
#include "fallback/gmm_sample.h"
#include "fallback/kmeans.h"
#include "fallback/ray_box.h"
#include "fallback/raytrace.h"
#include "fallback/simd.h"

#define GMMX_FALLBACK_ENTRY_POINTS(X)                              \
  X(em_step) X(em_window_scratch_size) X(em_step_window)           \
  X(kmeans) X(gmm_sample) X(sample_component_range)                \
  X(raytrace_mark) X(raytrace_mark_samples)                        \
  X(raytrace_mark_samples_stopping) X(raytrace_apply)              \
  X(csqmi_beams) X(ray_box)                                        \
  X(simd_isa) X(simd_float_lanes)

namespace gmmx::fallback {

/// One variant's entry points.
struct Kernels {
#define GMMX_FALLBACK_POINTER(name) decltype(&::gmmx::fallback::name) name;
  GMMX_FALLBACK_ENTRY_POINTS(GMMX_FALLBACK_POINTER)
#undef GMMX_FALLBACK_POINTER
};

/// A compiled ISA level.
struct IsaLevel {
  std::string_view name;   ///< "baseline", "avx2", "avx512" or "native" (the GMMX_ISA values)
  std::string_view march;  ///< what it was compiled for: "x86-64-v2", "x86-64-v3", "x86-64-v4", "native"
  bool supported = false;  ///< this CPU can run it
  std::string_view simd;   ///< its simd_isa() ("sse4.2", "avx2+fma", "avx512f"); empty when not supported
  int float_lanes = 0;     ///< its simd_float_lanes(); 0 when not supported
};

/// The compiled levels, in build order (cmake/GmmxIsa.cmake).
std::vector<IsaLevel> compiled_isas();

/// The level every fallback call runs, chosen on first use: GMMX_ISA when set (and not "auto"),
/// else native when compiled (a native build), else the widest level this CPU supports. Throws
/// std::invalid_argument, naming GMMX_ISA, when it names no level, a level this build did not
/// compile or one this CPU cannot run.
IsaLevel active_isa();

/// The entry points of a compiled level, for tests that compare variants. Throws
/// std::invalid_argument for a level not compiled or not supported by this CPU.
const Kernels& isa_kernels(std::string_view level);

}  // namespace gmmx::fallback
