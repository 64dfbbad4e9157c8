#include "reference/planner_reference.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

namespace gmmx::reference {

std::vector<double> squared_distance_brute(const std::vector<std::uint8_t>& sites, const Eigen::Vector3i& dims) {
  const int nx = dims.x(), ny = dims.y(), nz = dims.z();
  std::vector<Eigen::Vector3d> pts;
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x)
        if (sites[static_cast<std::size_t>(x + nx * (y + ny * z))]) pts.emplace_back(x, y, z);
  std::vector<double> out(sites.size(), std::numeric_limits<double>::infinity());
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x) {
        double best = std::numeric_limits<double>::infinity();
        for (const auto& p : pts) best = std::min(best, (p - Eigen::Vector3d(x, y, z)).squaredNorm());
        out[static_cast<std::size_t>(x + nx * (y + ny * z))] = best;
      }
  return out;
}

std::vector<std::uint8_t> frontier_mask_brute(const GridView& grid, const Box& bounds) {
  const auto& s = grid.spec;
  std::vector<std::uint8_t> mask(s.cell_count(), 0);
  const int offsets[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  for (int z = 0; z < s.dims.z(); ++z)
    for (int y = 0; y < s.dims.y(); ++y)
      for (int x = 0; x < s.dims.x(); ++x) {
        const std::size_t i = s.linear(x, y, z);
        if (grid.classify(i) != CellClass::Free) continue;
        bool unknown_neighbour = false;
        for (const auto& o : offsets) {
          const int a = x + o[0], b = y + o[1], c = z + o[2];
          if (s.in_bounds(a, b, c) && grid.classify(s.linear(a, b, c)) == CellClass::Unknown) unknown_neighbour = true;
        }
        if (unknown_neighbour && bounds.contains(s.center_of(x, y, z))) mask[i] = 1;
      }
  return mask;
}

std::vector<double> geodesic_bellman_ford(const GridView& grid, const std::vector<std::uint8_t>& sites) {
  const auto& s = grid.spec;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> d(s.cell_count(), inf);
  for (std::size_t i = 0; i < d.size(); ++i)
    if (sites[i] && grid.classify(i) == CellClass::Free) d[i] = 0.0;
  const double res = s.resolution_m;
  bool changed = true;
  while (changed) {
    changed = false;
    for (int z = 0; z < s.dims.z(); ++z)
      for (int y = 0; y < s.dims.y(); ++y)
        for (int x = 0; x < s.dims.x(); ++x) {
          const std::size_t i = s.linear(x, y, z);
          if (grid.classify(i) != CellClass::Free) continue;
          for (int dz = -1; dz <= 1; ++dz)
            for (int dy = -1; dy <= 1; ++dy)
              for (int dx = -1; dx <= 1; ++dx) {
                if (!dx && !dy && !dz) continue;
                if (!s.in_bounds(x + dx, y + dy, z + dz)) continue;
                const std::size_t j = s.linear(x + dx, y + dy, z + dz);
                if (grid.classify(j) != CellClass::Free) continue;
                const double cand = d[j] + res * std::sqrt(static_cast<double>(dx * dx + dy * dy + dz * dz));
                if (cand < d[i] - 1e-12) {
                  d[i] = cand;
                  changed = true;
                }
              }
        }
  }
  return d;
}

namespace {
double normal(double x, double var) { return std::exp(-x * x / (2.0 * var)) / std::sqrt(2.0 * std::numbers::pi * var); }
}  // namespace

double csqmi_closed_form(const std::vector<double>& o, const std::vector<double>& mu, double r_max, double sigma) {
  const std::size_t n = o.size();
  if (mu.size() != n) throw std::invalid_argument("csqmi_closed_form: o and mu differ in size");
  const double var2 = 2.0 * sigma * sigma;
  // Events 0..n: index 0 = no hit at r_max, index j = first occupied cell j (1-based).
  std::vector<double> p(n + 1), w(n + 1), pos(n + 1, r_max);
  double prefix_free = 1.0;
  for (std::size_t j = 1; j <= n; ++j) {
    p[j] = o[j - 1] * prefix_free;
    prefix_free *= 1.0 - o[j - 1];
    pos[j] = mu[j - 1];
  }
  p[0] = prefix_free;
  double C = 1.0;
  for (double oi : o) C *= oi * oi + (1.0 - oi) * (1.0 - oi);
  for (std::size_t l = 1; l <= n; ++l) {
    double tail = 1.0;
    for (std::size_t i = l + 1; i <= n; ++i) tail *= o[i - 1] * o[i - 1] + (1.0 - o[i - 1]) * (1.0 - o[i - 1]);
    w[l] = p[l] * p[l] * tail;
  }
  w[0] = p[0] * p[0];
  double sum_w = 0.0, sum_pp = 0.0, sum_pw = 0.0;
  for (std::size_t l = 0; l <= n; ++l) {
    sum_w += w[l];
    for (std::size_t j = 0; j <= n; ++j) {
      const double g = normal(pos[j] - pos[l], var2);
      sum_pp += p[j] * p[l] * g;
      sum_pw += p[j] * w[l] * g;
    }
  }
  return std::log(normal(0.0, var2) * sum_w) + std::log(C * sum_pp) - 2.0 * std::log(sum_pw);
}

double csqmi_enumerated(const std::vector<double>& o, const std::vector<double>& mu, double r_max, double sigma) {
  const std::size_t n = o.size();
  if (mu.size() != n || n > 16) throw std::invalid_argument("csqmi_enumerated: need o.size() == mu.size() <= 16");
  const std::size_t configs = std::size_t{1} << n;
  std::vector<double> pm(configs), mean(configs);
  double sum_pm2 = 0.0;
  for (std::size_t m = 0; m < configs; ++m) {
    double p = 1.0;
    double first = r_max;
    bool hit = false;
    for (std::size_t i = 0; i < n; ++i) {
      const bool occ = (m >> i) & 1u;
      p *= occ ? o[i] : 1.0 - o[i];
      if (occ && !hit) {
        first = mu[i];
        hit = true;
      }
    }
    pm[m] = p;
    mean[m] = first;
    sum_pm2 += p * p;
  }
  double lo = r_max, hi = r_max;
  for (double x : mu) {
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  lo -= 12.0 * sigma;
  hi += 12.0 * sigma;
  const double var = sigma * sigma;
  const int intervals = 2 * static_cast<int>(std::ceil((hi - lo) / (sigma / 40.0) / 2.0));  // even, h <= s/40
  const double h = (hi - lo) / intervals;
  double A = 0.0, Pz2 = 0.0, X = 0.0;
  for (int k = 0; k <= intervals; ++k) {
    const double z = lo + h * k;
    const double wk = (k == 0 || k == intervals) ? 1.0 : (k % 2 ? 4.0 : 2.0);
    double pz = 0.0, joint2 = 0.0, pm_joint = 0.0;
    for (std::size_t m = 0; m < configs; ++m) {
      const double joint = pm[m] * normal(z - mean[m], var);  // p(m, z)
      pz += joint;
      joint2 += joint * joint;
      pm_joint += pm[m] * joint;
    }
    A += wk * joint2;
    Pz2 += wk * pz * pz;
    X += wk * pz * pm_joint;
  }
  A *= h / 3.0;
  Pz2 *= h / 3.0;
  X *= h / 3.0;
  return std::log(A) + std::log(sum_pm2 * Pz2) - 2.0 * std::log(X);
}

}  // namespace gmmx::reference
