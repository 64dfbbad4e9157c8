#include "reference/raytrace_reference.h"

#include <algorithm>
#include <cmath>

namespace gmmx::reference {

namespace {

// Segment s + t d, t in [0, 1], against the box [lo, hi] per axis, in double. open: strict interior.
// Returns the t interval (t0 > t1 when empty).
void clip(const Eigen::Vector3d& s, const Eigen::Vector3d& d, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, bool open,
          double& t0, double& t1) {
  t0 = 0.0;
  t1 = 1.0;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0) {
      const bool in = open ? (s[a] > lo[a] && s[a] < hi[a]) : (s[a] >= lo[a] && s[a] <= hi[a]);
      if (!in) {
        t0 = 1.0;
        t1 = 0.0;
        return;
      }
      continue;
    }
    double a0 = (lo[a] - s[a]) / d[a], a1 = (hi[a] - s[a]) / d[a];
    if (a0 > a1) std::swap(a0, a1);
    t0 = std::max(t0, a0);
    t1 = std::min(t1, a1);
  }
}

}  // namespace

RayMarks raytrace_marks(const rt::RayBatch& batch, const rt::GridSpec& grid, std::span<const rt::CellBox> boxes,
                        double max_range_m, double eps_cells) {
  const std::size_t cells = grid.cell_count();
  RayMarks out{std::vector<std::uint8_t>(cells, 0), std::vector<std::uint8_t>(cells, 0)};
  std::vector<rt::CellBox> targets;
  if (boxes.empty()) targets.push_back(grid.whole());
  for (const auto& b : boxes) targets.push_back(rt::CellBox{b.lo.cwiseMax(0), b.hi.cwiseMin(grid.dims)});
  const double res = static_cast<double>(grid.resolution_m);
  const Eigen::Vector3d g0 = grid.origin_m.cast<double>();
  const std::size_t n = batch.ray_count();
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t oi = i;
    if (!batch.group_begin.empty()) {
      oi = static_cast<std::size_t>(std::upper_bound(batch.group_begin.begin(), batch.group_begin.end(), i) -
                                    batch.group_begin.begin()) - 1;
    } else if (batch.origin_count() == 1) {
      oi = 0;
    }
    const Eigen::Vector3d o(batch.origins_m[3 * oi], batch.origins_m[3 * oi + 1], batch.origins_m[3 * oi + 2]);
    Eigen::Vector3d p(batch.endpoints_m[3 * i], batch.endpoints_m[3 * i + 1], batch.endpoints_m[3 * i + 2]);
    bool occ = batch.occupied[i] != 0;
    if (max_range_m > 0.0 && (p - o).norm() > max_range_m) {
      p = o + (p - o) * (max_range_m / (p - o).norm());
      occ = false;
    }
    const Eigen::Vector3d s = (o - g0) / res, e = (p - g0) / res, d = e - s;
    const Eigen::Vector3i end_cell = e.array().floor().cast<int>();
    for (const rt::CellBox& b : targets) {
      if (b.empty()) continue;
      // Cells near the segment only.
      const Eigen::Vector3i lo = (s.cwiseMin(e).array() - 1.0).floor().cast<int>().max(b.lo.array());
      const Eigen::Vector3i hi = ((s.cwiseMax(e).array() + 2.0).floor().cast<int>()).min(b.hi.array());
      // Start cell of the clipped segment: floor of the entry point, clamped to the box.
      double c0, c1;
      clip(s, d, b.lo.cast<double>(), b.hi.cast<double>(), false, c0, c1);
      const bool hits_box = c0 <= c1;
      Eigen::Vector3i start = Eigen::Vector3i::Constant(-1);
      bool start_exact = false;
      if (hits_box) {
        const Eigen::Vector3d q = s + std::max(0.0, c0) * d;
        start = q.array().floor().cast<int>().max(b.lo.array()).min((b.hi.array() - 1)).matrix();
        // Exact only when the entry point is clearly inside a cell (not within eps of a face).
        const Eigen::Vector3d frac = q - q.array().floor().matrix();
        start_exact = (frac.array() > eps_cells).all() && (frac.array() < 1.0 - eps_cells).all() && b.contains(q.array().floor().cast<int>().matrix());
      }
      const Eigen::Vector3d efrac = e - e.array().floor().matrix();
      const bool end_exact = (efrac.array() > eps_cells).all() && (efrac.array() < 1.0 - eps_cells).all();
      for (int z = lo.z(); z < hi.z(); ++z) {
        for (int y = lo.y(); y < hi.y(); ++y) {
          for (int x = lo.x(); x < hi.x(); ++x) {
            const Eigen::Vector3i c(x, y, z);
            const Eigen::Vector3d clo = c.cast<double>(), chi = clo + Eigen::Vector3d::Ones();
            const std::size_t lin = static_cast<std::size_t>(x) +
                                    static_cast<std::size_t>(grid.dims.x()) *
                                        (static_cast<std::size_t>(y) + static_cast<std::size_t>(grid.dims.y()) * static_cast<std::size_t>(z));
            double t0, t1;
            // Through the interior shrunk by eps on every side: clear of every face, so any tracer
            // must visit the cell.
            clip(s, d, clo + Eigen::Vector3d::Constant(eps_cells), chi - Eigen::Vector3d::Constant(eps_cells), true, t0, t1);
            const bool crossed = t1 > t0;
            clip(s, d, clo - Eigen::Vector3d::Constant(eps_cells), chi + Eigen::Vector3d::Constant(eps_cells), false, t0, t1);
            const bool touched = t0 <= t1;
            const bool is_end = c == end_cell;
            // End cell near a face: which side holds e is a float decision.
            const bool end_maybe = touched && !end_exact && ((e - (clo + chi) / 2).cwiseAbs().array() <= 0.5 + eps_cells).all();
            // Next to an end point on a face, the float tracer may take this cell as the end cell and
            // mark it occupied instead of free: nothing is required of it then.
            const bool must = (crossed && !(occ && end_maybe)) || (start_exact && c == start) || (end_exact && is_end);
            const std::uint8_t mark_must = (occ && is_end && end_exact) ? rt::kMarkOccupied : rt::kMarkFree;
            if (must) out.lower[lin] |= mark_must;
            if (touched) {
              std::uint8_t m = rt::kMarkFree;
              if (occ && (is_end || end_maybe)) m |= rt::kMarkOccupied;
              out.upper[lin] |= m;
            }
          }
        }
      }
    }
  }
  return out;
}

void apply_marks(std::span<const std::uint8_t> marks, std::span<float> log_odds, std::span<std::uint8_t> observed,
                 const rt::LogOddsParams& params) {
  for (std::size_t i = 0; i < marks.size(); ++i) {
    if (!marks[i]) continue;
    const double l0 = observed[i] ? static_cast<double>(log_odds[i]) : 0.0;
    const double l = l0 + static_cast<double>((marks[i] & rt::kMarkOccupied) ? params.hit : params.miss);
    log_odds[i] = static_cast<float>(std::clamp(l, static_cast<double>(params.clamp_min), static_cast<double>(params.clamp_max)));
    observed[i] = 1;
  }
}

}  // namespace gmmx::reference
