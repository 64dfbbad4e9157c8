#include "runtime/csqmi.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include "fallback/csqmi.h"
#include "kernels/csqmi.h"
#include "runtime/runtime.h"

namespace gmmx::rt {

static_assert(kCsqmiMaxBandCells == GMMX_CSQMI_MAX_BAND - 1, "runtime/csqmi.h states the kernels' band limit");

#ifdef GMMX_HAVE_OPENCL
// runtime/csqmi_cl.cpp
void csqmi_cl(ClContext& ctx, const CsqmiGrid& grid, std::span<const float> endpoints, std::span<const float> beams,
              int n_steps, float delta, float r_max, float inv_4s2, int band, const std::vector<float>& kern,
              float certain_free_lo, float certain_occ_lo, std::span<float> out);
#endif

namespace {

float step_of(const CsqmiParams& p, float resolution_m) { return p.step_m > 0.0f ? p.step_m : resolution_m; }

void validate_params(const CsqmiParams& p, float resolution_m) {
  if (!std::isfinite(resolution_m) || !(resolution_m > 0.0f))
    throw std::invalid_argument("csqmi: grid resolution must be finite and > 0");
  if (!std::isfinite(p.r_max_m) || !(p.r_max_m > 0.0f)) throw std::invalid_argument("csqmi: r_max_m must be finite and > 0");
  if (!std::isfinite(p.step_m)) throw std::invalid_argument("csqmi: step_m is not finite");
  if (std::isnan(p.certain_free_log_odds) || std::isnan(p.certain_occupied_log_odds) ||
      !(p.certain_free_log_odds < p.certain_occupied_log_odds))
    throw std::invalid_argument("csqmi: need certain_free_log_odds < certain_occupied_log_odds (not NaN)");
  if (!std::isfinite(p.noise_sigma_m) || !(p.noise_sigma_m > 0.0f))
    throw std::invalid_argument("csqmi: noise_sigma_m must be finite and > 0");
  const double steps = std::floor(static_cast<double>(p.r_max_m) / static_cast<double>(step_of(p, resolution_m)) + 1e-6);
  if (steps < 1.0) throw std::invalid_argument("csqmi: r_max_m is shorter than one step");
  if (steps > 1e6) throw std::invalid_argument("csqmi: more than 1e6 samples per beam");
}

}  // namespace

int csqmi_steps(const CsqmiParams& params, float resolution_m) {
  validate_params(params, resolution_m);
  return static_cast<int>(
      std::floor(static_cast<double>(params.r_max_m) / static_cast<double>(step_of(params, resolution_m)) + 1e-6));
}

int csqmi_band(const CsqmiParams& params, float resolution_m) {
  validate_params(params, resolution_m);
  const double delta = step_of(params, resolution_m);
  int band = params.band_cells;
  if (band <= 0) band = static_cast<int>(std::ceil(6.0 * std::numbers::sqrt2 * static_cast<double>(params.noise_sigma_m) / delta));
  band = std::max(band, 1);
  if (band > GMMX_CSQMI_MAX_BAND - 1)
    throw std::invalid_argument("csqmi: band of " + std::to_string(band) + " cells exceeds the kernel's limit of " +
                                std::to_string(GMMX_CSQMI_MAX_BAND - 1) + " (noise_sigma_m too large for step_m)");
  return band;
}

std::vector<float> csqmi_kernel_weights(const CsqmiParams& params, float resolution_m) {
  const int band = csqmi_band(params, resolution_m);
  const double delta = step_of(params, resolution_m);
  const double s = static_cast<double>(params.noise_sigma_m);
  std::vector<float> k(static_cast<std::size_t>(band) + 1);
  for (int d = 0; d <= band; ++d) k[static_cast<std::size_t>(d)] = static_cast<float>(std::exp(-(d * delta) * (d * delta) / (4.0 * s * s)));
  return k;
}

std::vector<float> lidar_beam_subset(int n_elevations, int n_azimuths, float half_fov_rad) {
  if (n_elevations < 1 || n_azimuths < 1) throw std::invalid_argument("lidar_beam_subset: need >= 1 elevation and azimuth");
  if (!std::isfinite(half_fov_rad) || half_fov_rad < 0.0f || half_fov_rad >= static_cast<float>(std::numbers::pi / 2))
    throw std::invalid_argument("lidar_beam_subset: half_fov_rad must be in [0, pi/2)");
  std::vector<float> beams;
  beams.reserve(static_cast<std::size_t>(3 * n_elevations * n_azimuths));
  for (int i = 0; i < n_elevations; ++i) {
    const double h = static_cast<double>(half_fov_rad);
    const double el = n_elevations == 1 ? 0.0 : -h + 2.0 * h * i / (n_elevations - 1);
    for (int j = 0; j < n_azimuths; ++j) {
      const double az = 2.0 * std::numbers::pi * j / n_azimuths;
      beams.push_back(static_cast<float>(std::cos(el) * std::cos(az)));
      beams.push_back(static_cast<float>(std::cos(el) * std::sin(az)));
      beams.push_back(static_cast<float>(std::sin(el)));
    }
  }
  return beams;
}

void csqmi(Runtime& runtime, const CsqmiGrid& grid, const CsqmiParams& params, std::span<const float> endpoints,
           std::span<const float> beams, std::span<double> out_info_nats, std::vector<float>* out_per_beam) {
  // Validate once, before any backend runs.
  if ((grid.spec.dims.array() < 1).any()) throw std::invalid_argument("csqmi: grid dims must be >= 1 per axis");
  const std::size_t cells = grid.spec.cell_count();
  if (cells > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max()))
    throw std::invalid_argument("csqmi: grid has more than 2^31 - 1 cells");
  if (grid.log_odds.size() != cells || grid.observed.size() != cells)
    throw std::invalid_argument("csqmi: log_odds and observed must hold " + std::to_string(cells) + " values each");
  if (!grid.spec.origin_m.allFinite()) throw std::invalid_argument("csqmi: grid origin is not finite");
  const int n_steps = csqmi_steps(params, grid.spec.resolution_m);
  const int band = csqmi_band(params, grid.spec.resolution_m);
  const std::vector<float> kern = csqmi_kernel_weights(params, grid.spec.resolution_m);
  if (endpoints.size() % 4 != 0) throw std::invalid_argument("csqmi: endpoints must hold (x, y, z, yaw) per endpoint");
  if (beams.size() % 3 != 0) throw std::invalid_argument("csqmi: beams must hold (x, y, z) per beam");
  const std::size_t n_end = endpoints.size() / 4, n_beams = beams.size() / 3;
  if (out_info_nats.size() != n_end)
    throw std::invalid_argument("csqmi: out_info_nats must hold one value per endpoint (" + std::to_string(n_end) + ")");
  if (n_end * n_beams > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max()))
    throw std::invalid_argument("csqmi: more than 2^31 - 1 (endpoint, beam) pairs");
  for (float v : endpoints)
    if (!std::isfinite(v)) throw std::invalid_argument("csqmi: endpoint coordinate is not finite");
  for (std::size_t b = 0; b < n_beams; ++b) {
    const double x = beams[3 * b], y = beams[3 * b + 1], z = beams[3 * b + 2];
    const double norm = std::sqrt(x * x + y * y + z * z);
    if (!std::isfinite(norm) || std::abs(norm - 1.0) > 1e-3)
      throw std::invalid_argument("csqmi: beam " + std::to_string(b) + " is not a unit vector");
  }
  std::vector<float> per_beam(n_end * n_beams, 0.0f);
  const float delta = params.step_m > 0.0f ? params.step_m : grid.spec.resolution_m;
  const float inv_4s2 = 1.0f / (4.0f * params.noise_sigma_m * params.noise_sigma_m);
  if (!per_beam.empty()) {
    runtime.dispatch(
        "csqmi",
        [&](ClContext& ctx) {
#ifdef GMMX_HAVE_OPENCL
          csqmi_cl(ctx, grid, endpoints, beams, n_steps, delta, params.r_max_m, inv_4s2, band, kern,
                   params.certain_free_log_odds, params.certain_occupied_log_odds, per_beam);
#else
          (void)ctx;
          throw std::runtime_error("csqmi: built without OpenCL");
#endif
        },
        [&](const ThreadBudget& budget) {
          budget.run([&] {
            fallback::csqmi_beams(grid, endpoints, beams, n_steps, delta, params.r_max_m, inv_4s2, band, kern,
                                  params.certain_free_log_odds, params.certain_occupied_log_odds, per_beam);
          });
        });
  }
  // Fixed-order double reduction per endpoint (independent beams are summed, Sec. V-B).
  for (std::size_t e = 0; e < n_end; ++e) {
    double sum = 0.0;
    for (std::size_t b = 0; b < n_beams; ++b) sum += static_cast<double>(per_beam[e * n_beams + b]);
    out_info_nats[e] = sum;
  }
  if (out_per_beam) *out_per_beam = std::move(per_beam);
}

}  // namespace gmmx::rt
