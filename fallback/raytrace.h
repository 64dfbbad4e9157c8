#pragma once
// CPU body of the batched ray-tracing kernel (runtime/raytrace.h): pass 1 traces rays in parallel
// (TBB, inside the caller's ThreadBudget) into per-thread masks that are OR-reduced (no atomics, so
// the result is the same for any thread count); pass 2 applies the updates word-parallel with SIMD.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "runtime/raytrace_types.h"

namespace gmmx::fallback {

/// Inputs already validated by runtime/raytrace.cpp. boxes: clipped to the grid, non-empty.
/// group_begin: G + 1 offsets, or empty with G == N (one origin per ray).
void raytrace_mark(const rt::RayBatch& batch, std::span<const std::uint32_t> group_begin, const rt::GridSpec& grid,
                   std::span<const rt::CellBox> boxes, float max_range_m, std::vector<std::uint32_t>& marks);

/// Pass 1 for rays made of GMM samples (rt::SampleRays): each task draws its components' samples in
/// small chunks (fallback::sample_component_range, the very points gmm_sample writes) and traces them
/// at once, so the samples are never stored. Same marks as gmm_sample + raytrace_mark.
void raytrace_mark_samples(const rt::SampleRays& rays, const rt::GridSpec& grid, std::span<const rt::CellBox> boxes,
                           float max_range_m, std::vector<std::uint32_t>& marks);

/// raytrace_mark_samples with stopping walks (RaytraceOptions::free_stops_at_occupied): every ray is
/// walked from its origin through the whole grid and marks cells free up to the first one that is
/// occupied in `barrier` (a mask in the marks' layout: the grid's occupied cells, to which the cells
/// where the batch's occupied samples end are added); an occupied sample marks its end cell occupied
/// all the same. Only cells that `target` has a bit for are marked (empty: every cell).
void raytrace_mark_samples_stopping(const rt::SampleRays& rays, const rt::GridSpec& grid, float max_range_m,
                                    std::vector<std::uint32_t> barrier, std::span<const std::uint32_t> target,
                                    std::vector<std::uint32_t>& marks);

/// Applies marks to the arrays and returns (cells free, cells occupied).
rt::RaytraceStats raytrace_apply(std::span<const std::uint32_t> marks, const rt::GridSpec& grid, rt::RayGridArrays arrays,
                                 const rt::LogOddsParams& params);

}  // namespace gmmx::fallback
