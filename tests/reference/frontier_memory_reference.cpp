#include "reference/frontier_memory_reference.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

namespace gmmx::reference {

DenseFrontierMemory::DenseFrontierMemory(FrontierMemoryConfig config) : config_(config) { config_.validate(); }

void DenseFrontierMemory::reset(const Box& bounds) {
  if (!bounds.min.allFinite() || !bounds.max.allFinite() || bounds.empty())
    throw std::invalid_argument("DenseFrontierMemory::reset: bounds must be finite and non-empty");
  const auto res = static_cast<float>(config_.resolution_m);
  const Eigen::Vector3f margin(static_cast<float>(config_.margin_m), static_cast<float>(config_.margin_m),
                               static_cast<float>(config_.margin_z_m));
  const Box region{bounds.min - margin, bounds.max + margin};
  const Eigen::Vector3f cells = (region.size() / res).array().ceil();
  if ((cells.array() > 4096.0f).any() || cells.prod() > 6.4e7f)
    throw std::invalid_argument("DenseFrontierMemory::reset: the bounds need more than 64 M cells at " +
                                std::to_string(config_.resolution_m) + " m");
  bounds_ = bounds;
  spec_.origin_m = region.min;
  spec_.resolution_m = res;
  spec_.dims = cells.cast<int>().cwiseMax(1);
  state_.assign(spec_.cell_count(), kUnknown);
  near_rounds_.assign(spec_.cell_count(), 0);
  view_rounds_.assign(spec_.cell_count(), 0);
  given_up_.assign(spec_.cell_count(), 0);
  near_wall_.assign(spec_.cell_count(), 0);
  given_up_count_ = 0;
  frontiers_.clear();
  dist_.clear();
  target_.clear();
  source_.clear();
  nearest_ = SIZE_MAX;
  best_distance_m_ = std::numeric_limits<double>::infinity();
  stalled_rounds_ = 0;
}

void DenseFrontierMemory::update(const GridView& local, const Box& bounds) {
  if (!initialised() || bounds.min != bounds_.min || bounds.max != bounds_.max) reset(bounds);
  if (local.log_odds == nullptr || local.observed == nullptr || (local.spec.dims.array() <= 0).any())
    throw std::invalid_argument("DenseFrontierMemory::update: invalid local grid view");
  const GridSpec& ls = local.spec;
  if (!(ls.resolution_m > 0.0f) || ls.resolution_m * 32.0f < spec_.resolution_m)
    throw std::invalid_argument("DenseFrontierMemory::update: the local grid's cells must be at least 1/32 of the coarse cell");
  // Coarse cells that the local grid overlaps, as a sub-box [lo, hi) of the coarse grid.
  const Eigen::Vector3i lo = spec_.cell_of(ls.center_of(0, 0, 0)).cwiseMax(0);
  const Eigen::Vector3i hi =
      (spec_.cell_of(ls.center_of(ls.dims.x() - 1, ls.dims.y() - 1, ls.dims.z() - 1)) + Eigen::Vector3i::Ones())
          .cwiseMin(spec_.dims);
  if ((hi.array() <= lo.array()).any()) {
    find_frontiers();
    return;
  }
  const Eigen::Vector3i sub = hi - lo;
  const std::size_t sub_cells = static_cast<std::size_t>(sub.x()) * static_cast<std::size_t>(sub.y()) * static_cast<std::size_t>(sub.z());
  std::vector<std::uint16_t> free_count(sub_cells, 0), occupied_count(sub_cells, 0);
  const float thr = local.occupied_threshold_log_odds;
  // The sub-box coordinate of each local row, column and layer (-1: outside the region); the same
  // cell_of(center_of(...)) as per cell, once per axis.
  std::array<std::vector<int>, 3> axis;
  for (int a = 0; a < 3; ++a) {
    axis[a].resize(static_cast<std::size_t>(ls.dims[a]));
    for (int k = 0; k < ls.dims[a]; ++k) {
      Eigen::Vector3i at = Eigen::Vector3i::Zero();
      at[a] = k;
      const int c = spec_.cell_of(ls.center_of(at.x(), at.y(), at.z()))[a] - lo[a];
      axis[a][static_cast<std::size_t>(k)] = c >= 0 && c < sub[a] ? c : -1;
    }
  }
  for (int z = 0; z < ls.dims.z(); ++z) {
    const int cz = axis[2][static_cast<std::size_t>(z)];
    if (cz < 0) continue;
    for (int y = 0; y < ls.dims.y(); ++y) {
      const int cy = axis[1][static_cast<std::size_t>(y)];
      if (cy < 0) continue;
      const std::size_t row = static_cast<std::size_t>(sub.x()) * (static_cast<std::size_t>(cy) + static_cast<std::size_t>(sub.y()) * static_cast<std::size_t>(cz));
      for (int x = 0; x < ls.dims.x(); ++x) {
        const std::size_t i = ls.linear(x, y, z);
        const int cx = axis[0][static_cast<std::size_t>(x)];
        if (local.observed[i] == 0 || cx < 0) continue;
        const std::size_t j = row + static_cast<std::size_t>(cx);
        // NaN counts as occupied: never fly into it. A coarse cell holds at most
        // ceil(coarse / local resolution)^3 < 2^16 local cells (checked above).
        if (local.log_odds[i] <= thr)
          ++free_count[j];
        else
          ++occupied_count[j];
      }
    }
  }
  for (int z = 0; z < sub.z(); ++z)
    for (int y = 0; y < sub.y(); ++y)
      for (int x = 0; x < sub.x(); ++x) {
        const std::size_t j = static_cast<std::size_t>(x) +
                              static_cast<std::size_t>(sub.x()) * (static_cast<std::size_t>(y) + static_cast<std::size_t>(sub.y()) * static_cast<std::size_t>(z));
        const int nf = free_count[j], no = occupied_count[j];
        if (nf + no == 0) continue;
        state_[spec_.linear(lo.x() + x, lo.y() + y, lo.z() + z)] = no == 0 ? kFree : nf >= no ? kMixed : kOccupied;
      }
  update_walls(lo, hi);
  find_frontiers();
}

void DenseFrontierMemory::update_walls(const Eigen::Vector3i& lo, const Eigen::Vector3i& hi) {
  // near_wall = 3 x 3 x 3 dilation of (state >= kOccupied), separably: x, then y, then z. Cells in
  // [a, b) are recomputed; the passes read one more cell on each side where the grid has it.
  const Eigen::Vector3i a = (lo - Eigen::Vector3i::Ones()).cwiseMax(0);
  const Eigen::Vector3i b = (hi + Eigen::Vector3i::Ones()).cwiseMin(spec_.dims);
  const Eigen::Vector3i ea = (a - Eigen::Vector3i::Ones()).cwiseMax(0);
  const Eigen::Vector3i eb = (b + Eigen::Vector3i::Ones()).cwiseMin(spec_.dims);
  const Eigen::Vector3i e = eb - ea;  // the extended box the scratch covers
  const std::size_t ex = static_cast<std::size_t>(e.x()), exy = ex * static_cast<std::size_t>(e.y());
  wall_x_.assign(exy * static_cast<std::size_t>(e.z()), 0);
  wall_y_.assign(wall_x_.size(), 0);
  auto at = [&](int x, int y, int z) {
    return static_cast<std::size_t>(x - ea.x()) + ex * static_cast<std::size_t>(y - ea.y()) + exy * static_cast<std::size_t>(z - ea.z());
  };
  const int nx = spec_.dims.x();
  for (int z = ea.z(); z < eb.z(); ++z)
    for (int y = ea.y(); y < eb.y(); ++y) {
      const std::uint8_t* row = state_.data() + spec_.linear(0, y, z);
      for (int x = a.x(); x < b.x(); ++x) {
        const bool w = row[x] >= kOccupied || (x > 0 && row[x - 1] >= kOccupied) || (x + 1 < nx && row[x + 1] >= kOccupied);
        wall_x_[at(x, y, z)] = w;
      }
    }
  for (int z = ea.z(); z < eb.z(); ++z)
    for (int y = a.y(); y < b.y(); ++y)
      for (int x = a.x(); x < b.x(); ++x)
        wall_y_[at(x, y, z)] = wall_x_[at(x, y, z)] | (y > ea.y() ? wall_x_[at(x, y - 1, z)] : 0) |
                               (y + 1 < eb.y() ? wall_x_[at(x, y + 1, z)] : 0);
  for (int z = a.z(); z < b.z(); ++z)
    for (int y = a.y(); y < b.y(); ++y)
      for (int x = a.x(); x < b.x(); ++x)
        near_wall_[spec_.linear(x, y, z)] = wall_y_[at(x, y, z)] | (z > ea.z() ? wall_y_[at(x, y, z - 1)] : 0) |
                                            (z + 1 < eb.z() ? wall_y_[at(x, y, z + 1)] : 0);
}

void DenseFrontierMemory::find_frontiers() {
  frontiers_.clear();
  const int nx = spec_.dims.x(), ny = spec_.dims.y(), nz = spec_.dims.z();
  // Frontier cells and their unknown neighbours both have their centres inside the bounds: the
  // margin around them is for paths only.
  auto inside = [&](int x, int y, int z) {
    return spec_.in_bounds(x, y, z) && (config_.frontiers_in_margin || bounds_.contains(spec_.center_of(x, y, z)));
  };
  auto unknown = [&](int x, int y, int z) { return inside(x, y, z) && state_[spec_.linear(x, y, z)] == kUnknown; };
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x) {
        const std::size_t i = spec_.linear(x, y, z);
        if (state_[i] != kFree || given_up_[i] || !inside(x, y, z)) continue;
        if (unknown(x - 1, y, z) || unknown(x + 1, y, z) || unknown(x, y - 1, z) || unknown(x, y + 1, z) ||
            (!config_.horizontal_only && (unknown(x, y, z - 1) || unknown(x, y, z + 1))))
          frontiers_.push_back(i);
      }
}

void DenseFrontierMemory::note_position(const Eigen::Vector3f& position) {
  if (!initialised() || !position.allFinite()) return;
  const auto r = static_cast<float>(config_.give_up_radius_m);
  const Eigen::Vector3i lo = spec_.cell_of(position - Eigen::Vector3f::Constant(r)).cwiseMax(0);
  const Eigen::Vector3i hi = spec_.cell_of(position + Eigen::Vector3f::Constant(r)).cwiseMin(spec_.dims - Eigen::Vector3i::Ones());
  bool changed = false;
  for (int z = lo.z(); z <= hi.z(); ++z)
    for (int y = lo.y(); y <= hi.y(); ++y)
      for (int x = lo.x(); x <= hi.x(); ++x) {
        const std::size_t i = spec_.linear(x, y, z);
        if (given_up_[i] || (spec_.center_of(x, y, z) - position).norm() > r) continue;
        if (!std::binary_search(frontiers_.begin(), frontiers_.end(), i)) continue;
        if (++near_rounds_[i] >= config_.give_up_rounds) {
          given_up_[i] = 1;
          ++given_up_count_;
          changed = true;
        }
      }
  if (changed) std::erase_if(frontiers_, [&](std::size_t i) { return given_up_[i] != 0; });
  // The observability rule over every live frontier: in range, inside the field of view (half a cell
  // of slack in height), and no Occupied cell on a half-cell sampling of the line of sight.
  if (config_.view_give_up_rounds == 0) return;
  const double half = 0.5 * static_cast<double>(spec_.resolution_m);
  std::vector<std::size_t> retire;
  for (std::size_t i : frontiers_) {
    const Eigen::Vector3i c = spec_.cell_coords(i);
    const Eigen::Vector3f d = spec_.center_of(c.x(), c.y(), c.z()) - position;
    const double range = static_cast<double>(d.norm());
    if (range > config_.view_range_m) continue;
    if (std::abs(static_cast<double>(d.z())) - half >
        std::hypot(static_cast<double>(d.x()), static_cast<double>(d.y())) * std::tan(config_.view_half_fov_rad))
      continue;
    const int samples = static_cast<int>(std::ceil(static_cast<float>(range) / static_cast<float>(half)));
    bool blocked = false;
    for (int k = 1; k < samples && !blocked; ++k) {
      const Eigen::Vector3i s = spec_.cell_of(position + d * (static_cast<float>(k) / static_cast<float>(samples)));
      blocked = s != c && spec_.in_bounds(s.x(), s.y(), s.z()) && state_[spec_.linear(s.x(), s.y(), s.z())] == kOccupied;
    }
    if (blocked) continue;
    if (++view_rounds_[i] >= config_.view_give_up_rounds) retire.push_back(i);
  }
  for (std::size_t i : retire) {
    given_up_[i] = 1;
    ++given_up_count_;
  }
  if (!retire.empty()) std::erase_if(frontiers_, [&](std::size_t i) { return given_up_[i] != 0; });
}

void DenseFrontierMemory::give_up_around(std::size_t cell) {
  auto center = [&](std::size_t i) {
    const Eigen::Vector3i c = spec_.cell_coords(i);
    return spec_.center_of(c.x(), c.y(), c.z());
  };
  const Eigen::Vector3f c = center(cell);
  const auto r = static_cast<float>(config_.give_up_radius_m);
  for (std::size_t f : frontiers_) {
    if (f == cell || (center(f) - c).norm() <= r) {
      given_up_[f] = 1;
      ++given_up_count_;
    }
  }
  std::erase_if(frontiers_, [&](std::size_t i) { return given_up_[i] != 0; });
}

void DenseFrontierMemory::note_progress(double distance_m) {
  if (!initialised()) return;
  if (!std::isfinite(distance_m) || nearest_ == SIZE_MAX) {
    best_distance_m_ = std::numeric_limits<double>::infinity();
    stalled_rounds_ = 0;
    return;
  }
  if (distance_m < best_distance_m_ - config_.stall_progress_m || !std::isfinite(best_distance_m_)) {
    best_distance_m_ = distance_m;
    stalled_rounds_ = 0;
    return;
  }
  if (++stalled_rounds_ >= config_.stall_rounds) {
    give_up_around(nearest_);
    best_distance_m_ = std::numeric_limits<double>::infinity();
    stalled_rounds_ = 0;
  }
}

void DenseFrontierMemory::drop_given_up(const GridSpec& local, std::vector<std::uint8_t>& mask) const {
  if (!initialised() || given_up_count_ == 0) return;
  if (mask.size() != local.cell_count()) throw std::invalid_argument("DenseFrontierMemory::drop_given_up: mask size differs from the grid");
  for (int z = 0; z < local.dims.z(); ++z)
    for (int y = 0; y < local.dims.y(); ++y)
      for (int x = 0; x < local.dims.x(); ++x) {
        const std::size_t i = local.linear(x, y, z);
        if (!mask[i]) continue;
        const Eigen::Vector3i c = spec_.cell_of(local.center_of(x, y, z));
        if (spec_.in_bounds(c.x(), c.y(), c.z()) && given_up_[spec_.linear(c.x(), c.y(), c.z())]) mask[i] = 0;
      }
}

std::vector<float> DenseFrontierMemory::distance_at(const std::vector<Eigen::Vector3f>& queries) const {
  return distance_from(frontiers_, queries);
}

std::vector<float> DenseFrontierMemory::distance_to(const Eigen::Vector3f& goal, const std::vector<Eigen::Vector3f>& queries) const {
  std::vector<std::size_t> sources;
  if (initialised() && goal.allFinite()) {
    const Eigen::Vector3i c = spec_.cell_of(goal);
    if (spec_.in_bounds(c.x(), c.y(), c.z())) sources.push_back(spec_.linear(c.x(), c.y(), c.z()));
  }
  std::vector<float> out = distance_from(sources, queries);
  nearest_ = SIZE_MAX;  // the stall rule follows frontiers, not the goal
  return out;
}

std::vector<float> DenseFrontierMemory::distance_from(const std::vector<std::size_t>& sources,
                                                 const std::vector<Eigen::Vector3f>& queries) const {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  std::vector<float> out(queries.size(), kInf);
  nearest_ = SIZE_MAX;
  if (!initialised() || sources.empty() || queries.empty()) return out;
  const std::size_t n = spec_.cell_count();
  auto free_cell = [&](std::size_t i) { return state_[i] == kFree || state_[i] == kMixed; };
  // The 26 neighbours as linear offsets with their edge lengths, for the start cells and Dijkstra;
  // cells on the grid's faces take the bounds-checked path.
  const int nx = spec_.dims.x(), ny = spec_.dims.y(), nz = spec_.dims.z();
  const double res = spec_.resolution_m;
  const double step[4] = {0.0, res, res * std::sqrt(2.0), res * std::sqrt(3.0)};
  struct Step {
    int dx, dy, dz;
    std::ptrdiff_t offset;
    double length;
  };
  std::array<Step, 26> steps{};
  {
    std::size_t k = 0;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int order = std::abs(dx) + std::abs(dy) + std::abs(dz);
          if (order == 0) continue;
          steps[k++] = {dx, dy, dz, dx + static_cast<std::ptrdiff_t>(nx) * (dy + static_cast<std::ptrdiff_t>(ny) * dz),
                        step[order]};
        }
  }
  // Per query: the passable cells it may start from (its own, else its passable 26-neighbours) and the
  // distance from the point's cell to each.
  std::vector<std::vector<std::pair<std::size_t, double>>> starts(queries.size());
  std::vector<std::size_t> targets;
  for (std::size_t q = 0; q < queries.size(); ++q) {
    if (!queries[q].allFinite()) continue;
    const Eigen::Vector3i c = spec_.cell_of(queries[q]);
    if (!spec_.in_bounds(c.x(), c.y(), c.z())) continue;
    const std::size_t i = spec_.linear(c.x(), c.y(), c.z());
    if (free_cell(i)) {
      starts[q].emplace_back(i, 0.0);
    } else {
      for (const Step& st : steps) {
        if (!spec_.in_bounds(c.x() + st.dx, c.y() + st.dy, c.z() + st.dz)) continue;
        const std::size_t j = static_cast<std::size_t>(static_cast<std::ptrdiff_t>(i) + st.offset);
        if (free_cell(j)) starts[q].emplace_back(j, st.length);
      }
    }
    for (const auto& s : starts[q]) targets.push_back(s.first);
  }
  if (targets.empty()) return out;
  std::sort(targets.begin(), targets.end());
  targets.erase(std::unique(targets.begin(), targets.end()), targets.end());

  // Dijkstra from the live frontiers through Free cells, stopped once every target is settled.
  // dist_ and target_ persist between calls (+inf and 0 between them): only the cells reached and
  // the targets are reset after. Keys are float: paths of a few thousand cells keep 1e-5 relative.
  std::vector<float>& dist = dist_;
  if (dist.size() != n) dist.assign(n, kInf);
  if (source_.size() != n) source_.assign(n, 0);
  if (target_.size() != n) target_.assign(n, 0);
  for (std::size_t t : targets) target_[t] = 1;
  std::vector<std::size_t>& touched = touched_;
  touched.clear();
  const auto wall_factor = static_cast<float>(config_.wall_cost_factor);
  using Item = std::pair<float, std::uint32_t>;
  std::vector<Item>& heap = heap_;
  heap.clear();
  auto push = [&](float d, std::size_t j) {
    heap.emplace_back(d, static_cast<std::uint32_t>(j));
    std::push_heap(heap.begin(), heap.end(), std::greater<>());
  };
  for (std::size_t f : sources) {
    dist[f] = 0.0f;
    source_[f] = static_cast<std::uint32_t>(f);
    touched.push_back(f);
    heap.emplace_back(0.0f, static_cast<std::uint32_t>(f));
  }
  std::make_heap(heap.begin(), heap.end(), std::greater<>());
  std::size_t unsettled = targets.size();
  auto relax = [&](std::size_t i, float d, const Step& s) {
    const std::size_t j = static_cast<std::size_t>(static_cast<std::ptrdiff_t>(i) + s.offset);
    if (!free_cell(j)) return;
    const auto length = static_cast<float>(s.length);
    const float nd = d + (near_wall_[j] ? length * wall_factor : length);
    if (nd < dist[j]) {
      if (dist[j] == kInf) touched.push_back(j);
      dist[j] = nd;
      source_[j] = source_[i];
      push(nd, j);
    }
  };
  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), std::greater<>());
    const auto [d, i32] = heap.back();
    heap.pop_back();
    const std::size_t i = i32;
    if (d > dist[i]) continue;
    if (target_[i] && --unsettled == 0) break;
    const Eigen::Vector3i c = spec_.cell_coords(i);
    if (c.x() > 0 && c.y() > 0 && c.z() > 0 && c.x() + 1 < nx && c.y() + 1 < ny && c.z() + 1 < nz) {
      for (const Step& s : steps) relax(i, d, s);
    } else {
      for (const Step& s : steps)
        if (spec_.in_bounds(c.x() + s.dx, c.y() + s.dy, c.z() + s.dz))
          relax(i, d, s);
    }
  }
  for (std::size_t t : targets) target_[t] = 0;
  nearest_ = SIZE_MAX;
  for (std::size_t q = 0; q < queries.size(); ++q) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& [cell, offset] : starts[q]) {
      if (static_cast<double>(dist[cell]) + offset < best) {
        best = static_cast<double>(dist[cell]) + offset;
        if (q == 0) nearest_ = source_[cell];
      }
    }
    out[q] = static_cast<float>(best);
  }
  for (std::size_t i : touched) dist[i] = kInf;
  return out;
}

}  // namespace gmmx::reference
