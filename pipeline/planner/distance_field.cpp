#include "pipeline/planner/distance_field.h"

#include <algorithm>
#include <cstdint>
#include <cmath>
#include <functional>
#include <queue>
#include <stdexcept>
#include <utility>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace gmmx::planner {

FrontierMetric parse_frontier_metric(const std::string& text) {
  if (text == "euclidean") return FrontierMetric::Euclidean;
  if (text == "geodesic") return FrontierMetric::Geodesic;
  throw std::invalid_argument("unknown frontier metric '" + text + "' (expected euclidean or geodesic)");
}
namespace {

void check_dims(const Eigen::Vector3i& dims) {
  if ((dims.array() <= 0).any()) throw std::invalid_argument("distance transform: grid dims must be positive");
}

void check_grid(const GridView& grid) {
  check_dims(grid.spec.dims);
  if (!(grid.spec.resolution_m > 0.0f) || !std::isfinite(grid.spec.resolution_m))
    throw std::invalid_argument("distance field: grid resolution must be finite and positive");
  if (!grid.log_odds || !grid.observed) throw std::invalid_argument("distance field: grid view has null arrays");
}

/// Scratch of the 1D lower-envelope transform.
struct Envelope {
  std::vector<int> v;      // parabola apexes
  std::vector<double> z;   // boundaries between parabolas
  std::vector<float> f, d;
  explicit Envelope(int n) : v(static_cast<std::size_t>(n)), z(static_cast<std::size_t>(n) + 1),
                             f(static_cast<std::size_t>(n)), d(static_cast<std::size_t>(n)) {}

  /// d[q] = min_p (q - p)^2 + f[p] over the finite f[p] (Felzenszwalb-Huttenlocher, Alg. DT(f)).
  /// Boundaries in double: f + q^2 are exact integers in float, their quotients are not.
  void transform(int n) {
    // Fast paths: a line of sites only (common in unknown space) or without any site.
    bool all_zero = true, none = true;
    for (int q = 0; q < n; ++q) {
      const float fq = f[static_cast<std::size_t>(q)];
      all_zero = all_zero && fq == 0.0f;
      none = none && !(fq < kInfiniteDistance);
    }
    if (all_zero || none) {
      std::fill(d.begin(), d.begin() + n, all_zero ? 0.0f : kInfiniteDistance);
      return;
    }
    int k = -1;
    for (int q = 0; q < n; ++q) {
      const float fq = f[static_cast<std::size_t>(q)];
      if (!(fq < kInfiniteDistance)) continue;
      const double hq = static_cast<double>(fq) + static_cast<double>(q) * q;
      double s = 0.0;
      while (k >= 0) {
        const int p = v[static_cast<std::size_t>(k)];
        const double hp = static_cast<double>(f[static_cast<std::size_t>(p)]) + static_cast<double>(p) * p;
        s = (hq - hp) / (2.0 * (q - p));
        if (s <= z[static_cast<std::size_t>(k)]) --k;
        else break;
      }
      ++k;
      v[static_cast<std::size_t>(k)] = q;
      z[static_cast<std::size_t>(k)] = k == 0 ? -std::numeric_limits<double>::infinity() : s;
      z[static_cast<std::size_t>(k) + 1] = std::numeric_limits<double>::infinity();
    }
    if (k < 0) {
      std::fill(d.begin(), d.begin() + n, kInfiniteDistance);
      return;
    }
    k = 0;
    for (int q = 0; q < n; ++q) {
      while (z[static_cast<std::size_t>(k) + 1] < q) ++k;
      const int p = v[static_cast<std::size_t>(k)];
      const float dq = static_cast<float>(q - p);
      d[static_cast<std::size_t>(q)] = dq * dq + f[static_cast<std::size_t>(p)];
    }
  }
};

}  // namespace

namespace {

void check_transform_args(const std::uint8_t* sites, const Eigen::Vector3i& dims, const float* out, float z_scale) {
  check_dims(dims);
  if (!sites || !out) throw std::invalid_argument("distance transform: null array");
  if (!std::isfinite(z_scale) || z_scale < 1.0f) throw std::invalid_argument("distance transform: z_scale must be >= 1");
}

/// Pass 1 (z): 1D distance to the nearest site along z by a forward and a backward sweep, SIMD
/// across each xy plane (contiguous), threaded over xy chunks. Runs inside the caller's budget.
void z_pass(const std::uint8_t* sites, const Eigen::Vector3i& dims, float* out) {
  const int nz = dims.z();
  const std::size_t plane = static_cast<std::size_t>(dims.x()) * static_cast<std::size_t>(dims.y());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, plane, 2048), [&](const tbb::blocked_range<std::size_t>& r) {
    const std::size_t b = r.begin(), e = r.end();
    {
      float* o = out;
      const std::uint8_t* s = sites;
#pragma GCC ivdep
      for (std::size_t i = b; i < e; ++i) o[i] = s[i] ? 0.0f : kInfiniteDistance;
    }
    for (int z = 1; z < nz; ++z) {
      float* o = out + static_cast<std::size_t>(z) * plane;
      const float* prev = o - plane;
      const std::uint8_t* s = sites + static_cast<std::size_t>(z) * plane;
#pragma GCC ivdep
      for (std::size_t i = b; i < e; ++i) o[i] = s[i] ? 0.0f : prev[i] + 1.0f;
    }
    for (int z = nz - 2; z >= 0; --z) {
      float* o = out + static_cast<std::size_t>(z) * plane;
      const float* next = o + plane;
#pragma GCC ivdep
      for (std::size_t i = b; i < e; ++i) o[i] = std::min(o[i], next[i] + 1.0f);
    }
  });
}

/// acc[i] = min(acc[i], in[i] + add) over n contiguous values (vectorised).
inline void min_shifted(float* __restrict acc, const float* __restrict in, std::size_t n, float add) {
  for (std::size_t i = 0; i < n; ++i) acc[i] = std::min(acc[i], in[i] + add);
}

}  // namespace

void squared_distance_transform(const std::uint8_t* sites, const Eigen::Vector3i& dims, float* out,
                                const rt::ThreadBudget& budget, float z_scale) {
  check_transform_args(sites, dims, out, z_scale);
  const int nx = dims.x(), ny = dims.y(), nz = dims.z();
  const std::size_t plane = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  budget.run([&] {
    z_pass(sites, dims, out);
    // Pass 2 (x): lower envelope along contiguous x lines, of the squared (scaled) z distances.
    const std::size_t lines_x = static_cast<std::size_t>(ny) * static_cast<std::size_t>(nz);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, lines_x, 64), [&](const tbb::blocked_range<std::size_t>& r) {
      Envelope env(nx);
      for (std::size_t line = r.begin(); line != r.end(); ++line) {
        float* row = out + line * static_cast<std::size_t>(nx);
#pragma GCC ivdep
        for (int x = 0; x < nx; ++x) {
          const float dz = z_scale * row[x];
          env.f[static_cast<std::size_t>(x)] = dz * dz;
        }
        env.transform(nx);
        std::copy(env.d.begin(), env.d.begin() + nx, row);
      }
    });
    // Pass 3 (y): lower envelope along y (stride nx), per z slice.
    tbb::parallel_for(tbb::blocked_range<int>(0, nz, 1), [&](const tbb::blocked_range<int>& r) {
      Envelope env(ny);
      for (int z = r.begin(); z != r.end(); ++z) {
        float* slice = out + static_cast<std::size_t>(z) * plane;
        for (int x = 0; x < nx; ++x) {
          for (int y = 0; y < ny; ++y)
            env.f[static_cast<std::size_t>(y)] = slice[static_cast<std::size_t>(y) * static_cast<std::size_t>(nx) + static_cast<std::size_t>(x)];
          env.transform(ny);
          for (int y = 0; y < ny; ++y)
            slice[static_cast<std::size_t>(y) * static_cast<std::size_t>(nx) + static_cast<std::size_t>(x)] = env.d[static_cast<std::size_t>(y)];
        }
      }
    });
  });
}

void truncated_squared_distance_transform(const std::uint8_t* sites, const Eigen::Vector3i& dims, float* out,
                                          const rt::ThreadBudget& budget, float z_scale, int max_cells) {
  check_transform_args(sites, dims, out, z_scale);
  if (max_cells < 0) throw std::invalid_argument("distance transform: max_cells must be >= 0");
  const int nx = dims.x(), ny = dims.y(), nz = dims.z();
  const std::size_t plane = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  budget.run([&] {
    z_pass(sites, dims, out);
    // Pass 2 (x): d2(x) = min over |k| <= R of f(x + k) + k^2, f the squared scaled z distance. Any
    // minimiser of a value <= R^2 has k^2 <= R^2, so those values are exact; the others stay above R^2.
    const std::size_t lines_x = static_cast<std::size_t>(ny) * static_cast<std::size_t>(nz);
    const int rx = std::min(max_cells, nx - 1);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, lines_x, 64), [&](const tbb::blocked_range<std::size_t>& r) {
      std::vector<float> f(static_cast<std::size_t>(nx));
      for (std::size_t line = r.begin(); line != r.end(); ++line) {
        float* row = out + line * static_cast<std::size_t>(nx);
#pragma GCC ivdep
        for (int x = 0; x < nx; ++x) {
          const float dz = z_scale * row[x];
          f[static_cast<std::size_t>(x)] = dz * dz;
          row[x] = dz * dz;
        }
        for (int k = 1; k <= rx; ++k) {
          const float kk = static_cast<float>(k) * static_cast<float>(k);
          const std::size_t n = static_cast<std::size_t>(nx - k);
          min_shifted(row, f.data() + k, n, kk);  // site k cells to the right
          min_shifted(row + k, f.data(), n, kk);  // site k cells to the left
        }
      }
    });
    // Pass 3 (y): the same along y, SIMD across x, per z slice (the same argument keeps values <= R^2 exact).
    const int ry = std::min(max_cells, ny - 1);
    tbb::parallel_for(tbb::blocked_range<int>(0, nz, 1), [&](const tbb::blocked_range<int>& r) {
      std::vector<float> in(plane);
      for (int z = r.begin(); z != r.end(); ++z) {
        float* slice = out + static_cast<std::size_t>(z) * plane;
        std::copy(slice, slice + plane, in.begin());
        const std::size_t row = static_cast<std::size_t>(nx);
        for (int k = 1; k <= ry; ++k) {
          const float kk = static_cast<float>(k) * static_cast<float>(k);
          const std::size_t n = static_cast<std::size_t>(ny - k) * row;
          min_shifted(slice, in.data() + static_cast<std::size_t>(k) * row, n, kk);  // rows y + k
          min_shifted(slice + static_cast<std::size_t>(k) * row, in.data(), n, kk);  // rows y - k
        }
      }
    });
  });
}

float DistanceField::at_world(const Eigen::Vector3f& p) const {
  if (!p.allFinite()) return kInfiniteDistance;
  const Eigen::Vector3i c = spec.cell_of(p);
  if (!spec.in_bounds(c.x(), c.y(), c.z())) return kInfiniteDistance;
  return distance_m[spec.linear(c.x(), c.y(), c.z())];
}

namespace {

void euclidean_field(const GridSpec& spec, const std::uint8_t* sites, const rt::ThreadBudget& budget, DistanceField& field,
                     float z_scale = 1.0f, float exact_up_to_m = kInfiniteDistance) {
  field.spec = spec;
  field.z_scale = z_scale;
  field.distance_m.resize(spec.cell_count());
  // A range of R cells needs offsets up to R along x and y; beyond the grid's own extent it is exact anyway.
  const double range_cells = std::ceil(static_cast<double>(exact_up_to_m) / static_cast<double>(spec.resolution_m));
  if (range_cells < static_cast<double>(std::max(spec.dims.x(), spec.dims.y()))) {
    truncated_squared_distance_transform(sites, spec.dims, field.distance_m.data(), budget, z_scale,
                                         static_cast<int>(range_cells));
    field.exact_up_to_m = static_cast<float>(range_cells) * spec.resolution_m;
  } else {
    squared_distance_transform(sites, spec.dims, field.distance_m.data(), budget, z_scale);
    field.exact_up_to_m = kInfiniteDistance;
  }
  const float res = spec.resolution_m;
  float* d = field.distance_m.data();
  const std::size_t n = field.distance_m.size();
  budget.run([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14), [&](const tbb::blocked_range<std::size_t>& r) {
#pragma GCC ivdep
      for (std::size_t i = r.begin(); i < r.end(); ++i) d[i] = std::sqrt(d[i]) * res;
    });
  });
}

DistanceField euclidean_field(const GridSpec& spec, const std::uint8_t* sites, const rt::ThreadBudget& budget) {
  DistanceField field;
  euclidean_field(spec, sites, budget, field);
  return field;
}

}  // namespace

void obstacle_distance(const GridView& grid, const rt::ThreadBudget& budget, DistanceField& out,
                       std::vector<std::uint8_t>& sites, float z_scale, float exact_up_to_m) {
  check_grid(grid);
  if (!(exact_up_to_m >= 0.0f)) throw std::invalid_argument("obstacle_distance: exact_up_to_m must be >= 0");
  const std::size_t n = grid.spec.cell_count();
  sites.resize(n);
  const float thr = grid.occupied_threshold_log_odds;
  const float* lo = grid.log_odds;
  const std::uint8_t* obs = grid.observed;
  std::uint8_t* s = sites.data();
  budget.run([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14), [&](const tbb::blocked_range<std::size_t>& r) {
#pragma GCC ivdep
      for (std::size_t i = r.begin(); i < r.end(); ++i)
        s[i] = static_cast<std::uint8_t>(obs[i] == 0 || !(lo[i] <= thr));  // unknown or occupied (NaN: occupied)
    });
  });
  euclidean_field(grid.spec, sites.data(), budget, out, z_scale, exact_up_to_m);
}

DistanceField obstacle_distance(const GridView& grid, const rt::ThreadBudget& budget, float z_scale) {
  DistanceField out;
  std::vector<std::uint8_t> sites;
  obstacle_distance(grid, budget, out, sites, z_scale);
  return out;
}

std::vector<std::uint8_t> frontier_mask(const GridView& grid, const Box& bounds, const rt::ThreadBudget& budget) {
  std::vector<std::uint8_t> mask;
  frontier_mask(grid, bounds, budget, mask);
  return mask;
}

void frontier_mask(const GridView& grid, const Box& bounds, const rt::ThreadBudget& budget, std::vector<std::uint8_t>& mask) {
  check_grid(grid);
  const GridSpec& spec = grid.spec;
  const int nx = spec.dims.x(), ny = spec.dims.y(), nz = spec.dims.z();
  mask.resize(spec.cell_count());
  const float thr = grid.occupied_threshold_log_odds;
  budget.run([&] {
    const std::size_t sy = static_cast<std::size_t>(nx), sz = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
    const std::uint8_t* obs = grid.observed;
    tbb::parallel_for(tbb::blocked_range<int>(0, nz, 1), [&](const tbb::blocked_range<int>& r) {
      for (int z = r.begin(); z != r.end(); ++z)
        for (int y = 0; y < ny; ++y) {
          const std::size_t row = spec.linear(0, y, z);
          std::fill_n(mask.data() + row, nx, std::uint8_t{0});
          for (int x = 0; x < nx; ++x) {
            const std::size_t i = row + static_cast<std::size_t>(x);
            if (obs[i] == 0 || !(grid.log_odds[i] <= thr)) continue;  // not known free (NaN: not free)
            // An unknown 6-neighbour inside the grid (strides instead of coordinates).
            const bool unknown = (x > 0 && obs[i - 1] == 0) || (x + 1 < nx && obs[i + 1] == 0) ||
                                 (y > 0 && obs[i - sy] == 0) || (y + 1 < ny && obs[i + sy] == 0) ||
                                 (z > 0 && obs[i - sz] == 0) || (z + 1 < nz && obs[i + sz] == 0);
            if (!unknown || !bounds.contains(spec.center_of(x, y, z))) continue;
            mask[i] = 1;
          }
        }
    });
  });
}

namespace {

/// Dijkstra from the free sites; stops early once every cell in `targets` (if any) is settled.
DistanceField dijkstra(const GridView& grid, const std::vector<std::uint8_t>& sites, std::vector<std::size_t> targets) {
  check_grid(grid);
  const GridSpec& spec = grid.spec;
  const std::size_t n = spec.cell_count();
  if (sites.size() != n) throw std::invalid_argument("geodesic_distance: site mask size differs from the grid");
  const float thr = grid.occupied_threshold_log_odds;
  auto free_cell = [&](std::size_t i) { return grid.observed[i] != 0 && grid.log_odds[i] <= thr; };
  DistanceField field;
  field.spec = spec;
  field.distance_m.assign(n, kInfiniteDistance);
  std::vector<double> dist(n, std::numeric_limits<double>::infinity());
  using Item = std::pair<double, std::size_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> heap;
  for (std::size_t i = 0; i < n; ++i)
    if (sites[i] && free_cell(i)) {
      dist[i] = 0.0;
      heap.emplace(0.0, i);
    }
  const double res = spec.resolution_m;
  const double step[4] = {0.0, res, res * std::sqrt(2.0), res * std::sqrt(3.0)};
  std::sort(targets.begin(), targets.end());
  targets.erase(std::unique(targets.begin(), targets.end()), targets.end());
  std::size_t unsettled = targets.size();
  const bool early_stop = !targets.empty();
  while (!heap.empty()) {
    const auto [d, i] = heap.top();
    heap.pop();
    if (d > dist[i]) continue;  // stale entry
    if (early_stop && std::binary_search(targets.begin(), targets.end(), i) && --unsettled == 0) break;
    const Eigen::Vector3i c = spec.cell_coords(i);
    const int x = c.x(), y = c.y(), z = c.z();
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int order = std::abs(dx) + std::abs(dy) + std::abs(dz);
          if (order == 0 || !spec.in_bounds(x + dx, y + dy, z + dz)) continue;
          const std::size_t j = spec.linear(x + dx, y + dy, z + dz);
          if (!free_cell(j)) continue;
          const double nd = d + step[order];
          if (nd < dist[j]) {
            dist[j] = nd;
            heap.emplace(nd, j);
          }
        }
  }
  for (std::size_t i = 0; i < n; ++i) field.distance_m[i] = static_cast<float>(dist[i]);
  return field;
}

}  // namespace

DistanceField geodesic_distance(const GridView& grid, const std::vector<std::uint8_t>& sites) {
  return dijkstra(grid, sites, {});
}

std::vector<float> site_distance_at(const GridView& grid, const std::vector<std::uint8_t>& sites, FrontierMetric metric,
                                    const std::vector<Eigen::Vector3f>& queries, const rt::ThreadBudget& budget) {
  check_grid(grid);
  const GridSpec& spec = grid.spec;
  if (sites.size() != spec.cell_count()) throw std::invalid_argument("site_distance_at: site mask size differs from the grid");
  std::vector<float> out(queries.size(), kInfiniteDistance);
  std::vector<std::size_t> cells;  // query cell per query, or SIZE_MAX outside
  cells.reserve(queries.size());
  for (const auto& q : queries) {
    const Eigen::Vector3i c = q.allFinite() ? spec.cell_of(q) : Eigen::Vector3i(-1, -1, -1);
    cells.push_back(spec.in_bounds(c.x(), c.y(), c.z()) ? spec.linear(c.x(), c.y(), c.z()) : SIZE_MAX);
  }
  std::vector<std::size_t> inside;
  for (std::size_t c : cells)
    if (c != SIZE_MAX) inside.push_back(c);
  if (inside.empty()) return out;
  DistanceField field;
  if (metric == FrontierMetric::Geodesic) {
    field = dijkstra(grid, sites, inside);
  } else {
    std::vector<Eigen::Vector3i> list;
    for (std::size_t i = 0; i < sites.size(); ++i)
      if (sites[i]) list.push_back(spec.cell_coords(i));
    if (list.size() * inside.size() > 8 * spec.cell_count()) {
      field = site_distance(grid, sites, metric, budget);
    } else {
      for (std::size_t k = 0; k < cells.size(); ++k) {
        if (cells[k] == SIZE_MAX || list.empty()) continue;
        const Eigen::Vector3i q = spec.cell_coords(cells[k]);
        int best = std::numeric_limits<int>::max();
        for (const auto& p : list) best = std::min(best, (p - q).squaredNorm());
        out[k] = std::sqrt(static_cast<float>(best)) * spec.resolution_m;  // as euclidean_field: sqrt(d2) * res
      }
      return out;
    }
  }
  for (std::size_t k = 0; k < cells.size(); ++k)
    if (cells[k] != SIZE_MAX) out[k] = field.distance_m[cells[k]];
  return out;
}

DistanceField site_distance(const GridView& grid, const std::vector<std::uint8_t>& sites, FrontierMetric metric,
                            const rt::ThreadBudget& budget) {
  check_grid(grid);
  if (sites.size() != grid.spec.cell_count()) throw std::invalid_argument("site_distance: site mask size differs from the grid");
  if (metric == FrontierMetric::Geodesic) return geodesic_distance(grid, sites);
  return euclidean_field(grid.spec, sites.data(), budget);
}

}  // namespace gmmx::planner
