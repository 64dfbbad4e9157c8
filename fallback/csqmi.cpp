#include "fallback/csqmi.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "kernels/csqmi.h"

namespace gmmx::fallback::GMMX_FALLBACK_ISA {  // one variant per ISA level (fallback/dispatch.h)

void csqmi_beams(const rt::CsqmiGrid& grid, std::span<const float> endpoints,
                 std::span<const float> beams, int n_steps, float delta, float r_max, float inv_4s2, int band,
                 const std::vector<float>& kern, float certain_free_lo, float certain_occ_lo, std::span<float> out) {
  const int n_beams = static_cast<int>(beams.size() / 3);
  const std::size_t items = out.size();
  const float* lo = grid.log_odds.data();
  const std::uint8_t* obs = grid.observed.data();
  const int nx = grid.spec.dims.x(), ny = grid.spec.dims.y(), nz = grid.spec.dims.z();
  const float gx = grid.spec.origin_m.x(), gy = grid.spec.origin_m.y(), gz = grid.spec.origin_m.z();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, items, 16), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const int e = static_cast<int>(i / static_cast<std::size_t>(n_beams));
      const int b = static_cast<int>(i % static_cast<std::size_t>(n_beams));
      out[i] = gmmx_csqmi_item(lo, obs, nx, ny, nz, gx, gy, gz, grid.spec.resolution_m, endpoints.data(), beams.data(), e, b,
                               n_steps, delta, r_max, inv_4s2, band, kern.data(), certain_free_lo, certain_occ_lo);
    }
  });
}

}  // namespace gmmx::fallback::GMMX_FALLBACK_ISA
