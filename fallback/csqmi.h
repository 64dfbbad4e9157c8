#pragma once
// CPU body of the CSQMI kernel (runtime/csqmi.h): one kernels/csqmi.h beam per (endpoint, beam), TBB
// across beams inside the caller's TBB arena (the runtime's ThreadBudget).

#include <span>
#include <vector>

#include "runtime/csqmi_types.h"

namespace gmmx::fallback {

/// Inputs validated by runtime/csqmi.cpp. out: n_endpoints * n_beams floats, endpoint-major.
void csqmi_beams(const rt::CsqmiGrid& grid, std::span<const float> endpoints,
                 std::span<const float> beams, int n_steps, float delta, float r_max, float inv_4s2, int band,
                 const std::vector<float>& kern, float certain_free_lo, float certain_occ_lo, std::span<float> out);

}  // namespace gmmx::fallback
