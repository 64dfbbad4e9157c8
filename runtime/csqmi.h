#pragma once
// CSQMI at primitive endpoints (Section V-B, Charrow et al. ICRA 2015): for every endpoint and every
// beam of a beam subset, the Cauchy-Schwarz quadratic mutual information between the cells along the
// beam and the beam's range measurement, summed over the beams of each endpoint. The per-beam math
// is kernels/csqmi.h (the closed form, its scaling and its band truncation are documented there).
//
// Backends: kernels/csqmi.cl (one work item per (endpoint, beam), float only) and fallback/csqmi.cpp
// (TBB across beams inside the budget). Both write float per-beam values that are summed here per
// endpoint in double, in beam order, so the result does not depend on the thread count.

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "runtime/csqmi_types.h"

namespace gmmx::rt {

class Runtime;

struct CsqmiParams {
  float r_max_m = 5.0f;          ///< beam length: the paper's mapping range r_max (Sec. VI)
  float step_m = 0.0f;           ///< sample spacing delta along a beam; <= 0: one cell (resolution_m)
  float noise_sigma_m = 0.1f;    ///< range noise s: half a 0.2 m cell, the grid's quantisation dominates the VLP-16's 3 cm
  int band_cells = 0;            ///< |j - l| truncation; <= 0: ceil(6 sqrt(2) s / delta), where N(., 2 s^2) < 2e-8 of its peak
  /// Known cells with log-odds <= this count as certainly free (o = 0) and those >= certain_occupied
  /// as certainly occupied (o = 1). Off (+-inf) by default: plain CSQMI of the grid's probabilities.
  /// The planner sets them to the map's clamps (see PlannerConfig).
  float certain_free_log_odds = -std::numeric_limits<float>::infinity();
  float certain_occupied_log_odds = std::numeric_limits<float>::infinity();
};

/// Samples per beam, floor(r_max / delta) (delta from params/grid).
int csqmi_steps(const CsqmiParams& params, float resolution_m);
/// The widest band the kernels take (their GMMX_CSQMI_MAX_BAND - 1), for configs to check against.
inline constexpr int kCsqmiMaxBandCells = 63;
/// The band actually used (validated, <= kCsqmiMaxBandCells).
int csqmi_band(const CsqmiParams& params, float resolution_m);
/// K(d delta) = exp(-(d delta)^2 / (4 s^2)), d = 0..band.
std::vector<float> csqmi_kernel_weights(const CsqmiParams& params, float resolution_m);

/// CSQMI per endpoint. endpoints: (x, y, z, yaw) per endpoint, world frame, m / rad; beams: unit
/// (x, y, z) per beam in the level sensor frame (x forward, z up), rotated by each endpoint's yaw.
/// out_info_nats receives one value per endpoint (sum over beams); out_per_beam, when given, receives
/// the float per-beam values (endpoint-major). Throws std::invalid_argument on malformed input
/// (sizes, non-finite values, non-unit beams, bad params).
void csqmi(Runtime& runtime, const CsqmiGrid& grid, const CsqmiParams& params, std::span<const float> endpoints,
           std::span<const float> beams, std::span<double> out_info_nats, std::vector<float>* out_per_beam = nullptr);

/// A beam subset of a spinning LiDAR: n_elevations evenly spaced over [-half_fov, +half_fov] (both
/// ends included; 0 when n_elevations == 1) times n_azimuths evenly spaced over 360 deg starting at 0.
/// Returns 3 floats per beam.
std::vector<float> lidar_beam_subset(int n_elevations, int n_azimuths, float half_fov_rad);

}  // namespace gmmx::rt
