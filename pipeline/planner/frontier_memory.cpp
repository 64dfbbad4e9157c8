#include "pipeline/planner/frontier_memory.h"

#include <algorithm>
#include <functional>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include "pipeline/field_check.h"

namespace gmmx::planner {

GlobalFrontierMode parse_global_frontier_mode(const std::string& text) {
  if (text == "off") return GlobalFrontierMode::Off;
  if (text == "fallback") return GlobalFrontierMode::Fallback;
  if (text == "always") return GlobalFrontierMode::Always;
  throw std::invalid_argument("unknown global frontier mode '" + text + "' (expected off, fallback or always)");
}

void FrontierMemoryConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.positive("resolution_m", resolution_m);
  f.non_negative("give_up_radius_m", give_up_radius_m);
  f.integer("give_up_rounds", give_up_rounds, 1, 60000);
  f.integer("stall_rounds", stall_rounds, 1);
  f.non_negative("stall_progress_m", stall_progress_m);
  f.integer("view_give_up_rounds", view_give_up_rounds, 0, 60000);
  f.positive("view_range_m", view_range_m);
  f.in("view_half_fov_rad", view_half_fov_rad, 0.0, {"pi/2", 1.5707963}, "[)");
  f.in("wall_cost_factor", wall_cost_factor, 1.0, FieldCheck::kInf, "[)");
  f.in("margin_m", margin_m, 0.0, 100.0);
  f.in("margin_z_m", margin_z_m, 0.0, 100.0);
  f.integer("memory_limit_bytes", memory_limit_bytes, std::size_t{1});
}

namespace {
constexpr float kInf = std::numeric_limits<float>::infinity();
bool passable(std::uint8_t s) { return s == FrontierMemory::kFree || s == FrontierMemory::kMixed; }
}  // namespace

FrontierMemory::Block FrontierMemory::empty_block() {
  Block b;
  b.state.fill(kUnknown);
  b.flags.fill(0);
  b.near_rounds.fill(0);
  b.view_rounds.fill(0);
  b.frontier_slot.fill(kNone);
  b.dist.fill(kInf);
  b.source.fill(0);
  b.neighbour.fill(kNone);
  return b;
}

FrontierMemory::FrontierMemory(FrontierMemoryConfig config) : config_(config), blocks_(1, empty_block()) {
  config_.validate();
  blocks_.set_memory_limit_bytes(config_.memory_limit_bytes);
}

void FrontierMemory::reset(const Box& bounds) {
  if (!bounds.min.allFinite() || !bounds.max.allFinite() || bounds.empty())
    throw std::invalid_argument("FrontierMemory::reset: bounds must be finite and non-empty");
  const auto res = static_cast<float>(config_.resolution_m);
  const Eigen::Vector3f margin(static_cast<float>(config_.margin_m), static_cast<float>(config_.margin_m),
                               static_cast<float>(config_.margin_z_m));
  const Box region{bounds.min - margin, bounds.max + margin};
  const Eigen::Vector3f cells = (region.size() / res).array().ceil();
  // Linear indices (the tie order of Dijkstra, frontiers()) stay below 2^60.
  if ((cells.array() > static_cast<float>(1 << 20)).any())
    throw std::invalid_argument("FrontierMemory::reset: the bounds need more than 2^20 cells along an axis at " +
                                std::to_string(config_.resolution_m) + " m");
  bounds_ = bounds;
  spec_.origin_m = region.min;
  spec_.resolution_m = res;
  spec_.dims = cells.cast<int>().cwiseMax(1);
  blocks_.clear();
  given_up_count_ = 0;
  frontiers_.clear();
  has_nearest_ = false;
  best_distance_m_ = std::numeric_limits<double>::infinity();
  stalled_rounds_ = 0;
  initialised_ = true;
}

FrontierMemory::Ref FrontierMemory::find(const Eigen::Vector3i& c) const {
  if (!spec_.in_bounds(c.x(), c.y(), c.z())) return {};
  const Block* b = blocks_.find(Eigen::Vector3i(c.x() >> kBlockEdgeLog2, c.y() >> kBlockEdgeLog2, c.z() >> kBlockEdgeLog2));
  if (b == nullptr) return {};
  constexpr int m = kBlockEdge - 1;
  return {b->neighbour[13], static_cast<std::uint32_t>(local_index(c.x() & m, c.y() & m, c.z() & m))};
}

FrontierMemory::Ref FrontierMemory::create(const Eigen::Vector3i& c) {
  const Eigen::Vector3i k(c.x() >> kBlockEdgeLog2, c.y() >> kBlockEdgeLog2, c.z() >> kBlockEdgeLog2);
  const std::size_t before = blocks_.size();
  Block* b = nullptr;
  try {
    b = &blocks_.get_or_create(k);
  } catch (const std::length_error& e) {
    throw std::length_error(std::string("FrontierMemory: ") + e.what());
  }
  if (blocks_.size() != before) {  // new: link it with the allocated blocks around it
    const auto self = static_cast<std::uint32_t>(before);
    b->neighbour[13] = self;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int o = (dx + 1) + 3 * (dy + 1) + 9 * (dz + 1);
          if (o == 13) continue;
          if (Block* n = blocks_.find(k + Eigen::Vector3i(dx, dy, dz))) {
            b->neighbour[static_cast<std::size_t>(o)] = n->neighbour[13];
            n->neighbour[static_cast<std::size_t>(26 - o)] = self;
          }
        }
  }
  constexpr int m = kBlockEdge - 1;
  return {b->neighbour[13], static_cast<std::uint32_t>(local_index(c.x() & m, c.y() & m, c.z() & m))};
}

FrontierMemory::Ref FrontierMemory::step(const Ref& r, int dx, int dy, int dz) const {
  constexpr int m = kBlockEdge - 1;
  const int l = static_cast<int>(r.cell);
  const int x = (l & m) + dx, y = ((l >> kBlockEdgeLog2) & m) + dy, z = (l >> (2 * kBlockEdgeLog2)) + dz;
  // x >> 3 is -1, 0 or 1 for x in [-1, 8]: the neighbour block on that side.
  const int o = ((x >> kBlockEdgeLog2) + 1) + 3 * ((y >> kBlockEdgeLog2) + 1) + 9 * ((z >> kBlockEdgeLog2) + 1);
  const std::uint32_t nb = blocks_.block(r.block).neighbour[static_cast<std::size_t>(o)];
  if (nb == kNone) return {};
  return {nb, static_cast<std::uint32_t>(local_index(x & m, y & m, z & m))};
}

Eigen::Vector3i FrontierMemory::coords(const Ref& r) const {
  constexpr int m = kBlockEdge - 1;
  const int l = static_cast<int>(r.cell);
  const Eigen::Vector3i& k = blocks_.key(r.block);
  return {(k.x() << kBlockEdgeLog2) + (l & m), (k.y() << kBlockEdgeLog2) + ((l >> kBlockEdgeLog2) & m),
          (k.z() << kBlockEdgeLog2) + (l >> (2 * kBlockEdgeLog2))};
}

std::uint8_t FrontierMemory::state_at(const Eigen::Vector3i& c) const { return state(find(c)); }

bool FrontierMemory::given_up_at(const Eigen::Vector3i& c) const {
  const Ref r = find(c);
  return r.valid() && (blocks_.block(r.block).flags[r.cell] & kGivenUp) != 0;
}

std::vector<std::size_t> FrontierMemory::frontiers() const {
  std::vector<std::size_t> out;
  out.reserve(frontiers_.size());
  for (const Ref& r : frontiers_) {
    const Eigen::Vector3i c = coords(r);
    out.push_back(spec_.linear(c.x(), c.y(), c.z()));
  }
  std::sort(out.begin(), out.end());
  return out;
}

bool FrontierMemory::inside(const Eigen::Vector3i& c) const {
  // Frontier cells and their unknown neighbours both have their centres inside the bounds: the
  // margin around them is for paths only.
  return spec_.in_bounds(c.x(), c.y(), c.z()) &&
         (config_.frontiers_in_margin || bounds_.contains(spec_.center_of(c.x(), c.y(), c.z())));
}

bool FrontierMemory::is_frontier(const Ref& r) const {
  const Block& b = blocks_.block(r.block);
  if (b.state[r.cell] != kFree || (b.flags[r.cell] & kGivenUp) != 0) return false;
  const Eigen::Vector3i c = coords(r);
  if (!inside(c)) return false;
  auto unknown = [&](int dx, int dy, int dz) {
    return inside(c + Eigen::Vector3i(dx, dy, dz)) && state(step(r, dx, dy, dz)) == kUnknown;
  };
  return unknown(-1, 0, 0) || unknown(1, 0, 0) || unknown(0, -1, 0) || unknown(0, 1, 0) ||
         (!config_.horizontal_only && (unknown(0, 0, -1) || unknown(0, 0, 1)));
}

void FrontierMemory::set_frontier(const Ref& r, bool on) {
  Block& b = blocks_.block(r.block);
  if (((b.flags[r.cell] & kFrontier) != 0) == on) return;
  if (on) {
    b.frontier_slot[r.cell] = static_cast<std::uint32_t>(frontiers_.size());
    frontiers_.push_back(r);
    b.flags[r.cell] |= kFrontier;
  } else {  // swap with the last entry
    const std::uint32_t slot = b.frontier_slot[r.cell];
    const Ref last = frontiers_.back();
    frontiers_[slot] = last;
    blocks_.block(last.block).frontier_slot[last.cell] = slot;
    frontiers_.pop_back();
    b.frontier_slot[r.cell] = kNone;
    b.flags[r.cell] = static_cast<std::uint8_t>(b.flags[r.cell] & ~kFrontier);
  }
}

void FrontierMemory::give_up(const Ref& r) {
  flags(r) |= kGivenUp;
  ++given_up_count_;
  set_frontier(r, false);
}

void FrontierMemory::update(const GridView& local, const Box& bounds) {
  if (!initialised_ || bounds.min != bounds_.min || bounds.max != bounds_.max) reset(bounds);
  if (local.log_odds == nullptr || local.observed == nullptr || (local.spec.dims.array() <= 0).any())
    throw std::invalid_argument("FrontierMemory::update: invalid local grid view");
  const GridSpec& ls = local.spec;
  if (!(ls.resolution_m > 0.0f) || ls.resolution_m * 32.0f < spec_.resolution_m)
    throw std::invalid_argument("FrontierMemory::update: the local grid's cells must be at least 1/32 of the coarse cell");
  // Coarse cells that the local grid overlaps, as a sub-box [lo, hi) of the region.
  const Eigen::Vector3i lo = spec_.cell_of(ls.center_of(0, 0, 0)).cwiseMax(0);
  const Eigen::Vector3i hi =
      (spec_.cell_of(ls.center_of(ls.dims.x() - 1, ls.dims.y() - 1, ls.dims.z() - 1)) + Eigen::Vector3i::Ones())
          .cwiseMin(spec_.dims);
  if ((hi.array() <= lo.array()).any()) return;
  const Eigen::Vector3i sub = hi - lo;
  const std::size_t sub_cells = static_cast<std::size_t>(sub.x()) * static_cast<std::size_t>(sub.y()) * static_cast<std::size_t>(sub.z());
  free_count_.assign(sub_cells, 0);
  occupied_count_.assign(sub_cells, 0);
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
          ++free_count_[j];
        else
          ++occupied_count_[j];
      }
    }
  }
  // The observed coarse cells and their new states; their blocks are allocated first, so that a
  // memory limit reached leaves the memory as it was.
  std::vector<std::pair<Ref, std::uint8_t>>& pending = changed_;
  pending.clear();
  Eigen::Vector3i last_block(std::numeric_limits<int>::min(), 0, 0);
  std::uint32_t last_index = kNone;
  for (int z = 0; z < sub.z(); ++z)
    for (int y = 0; y < sub.y(); ++y)
      for (int x = 0; x < sub.x(); ++x) {
        const std::size_t j = static_cast<std::size_t>(x) +
                              static_cast<std::size_t>(sub.x()) * (static_cast<std::size_t>(y) + static_cast<std::size_t>(sub.y()) * static_cast<std::size_t>(z));
        const int nf = free_count_[j], no = occupied_count_[j];
        if (nf + no == 0) continue;
        const std::uint8_t s = no == 0 ? kFree : nf >= no ? kMixed : kOccupied;
        const Eigen::Vector3i c = lo + Eigen::Vector3i(x, y, z);
        const Eigen::Vector3i k(c.x() >> kBlockEdgeLog2, c.y() >> kBlockEdgeLog2, c.z() >> kBlockEdgeLog2);
        Ref r;
        if (k == last_block) {  // a row's cells share blocks: one hash lookup per block and row
          constexpr int m = kBlockEdge - 1;
          r = {last_index, static_cast<std::uint32_t>(local_index(c.x() & m, c.y() & m, c.z() & m))};
        } else {
          r = create(c);
          last_block = k;
          last_index = r.block;
        }
        pending.emplace_back(r, s);
      }
  // Write the states; `changed_` keeps the cells whose state changed, with their old states.
  std::size_t n_changed = 0;
  for (std::size_t k = 0; k < pending.size(); ++k) {
    const auto [r, s] = pending[k];  // a copy: the entry may be overwritten below
    std::uint8_t& st = blocks_.block(r.block).state[r.cell];
    if (st == s) continue;
    pending[n_changed++] = {r, st};
    st = s;
  }
  pending.resize(n_changed);

  auto mark = [&](const Ref& r) {
    if (!r.valid()) return;
    std::uint8_t& f = flags(r);
    if (f & kDirty) return;
    f |= kDirty;
    dirty_.push_back(r);
  };
  auto unmark = [&](const Ref& r) { flags(r) = static_cast<std::uint8_t>(flags(r) & ~kDirty); };
  // near_wall = 3 x 3 x 3 dilation of (state >= kOccupied): recomputed at every changed cell, and
  // around those whose wall class changed. Unknown cells of allocated blocks may hold a stale flag:
  // only passable cells' flags are read, and a cell is recomputed when it becomes known.
  dirty_.clear();
  for (const auto& [r, old] : changed_) {
    if ((old >= kOccupied) == (state(r) >= kOccupied)) {
      mark(r);
      continue;
    }
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) mark(step(r, dx, dy, dz));
  }
  for (const Ref& r : dirty_) {
    bool wall = false;
    for (int dz = -1; dz <= 1 && !wall; ++dz)
      for (int dy = -1; dy <= 1 && !wall; ++dy)
        for (int dx = -1; dx <= 1 && !wall; ++dx) wall = state(step(r, dx, dy, dz)) >= kOccupied;
    std::uint8_t& f = flags(r);
    f = static_cast<std::uint8_t>(wall ? (f | kNearWall) : (f & ~kNearWall));
    unmark(r);
  }
  // A cell's frontier flag depends on its own state and its face neighbours' (in x and y only when
  // horizontal_only): recomputed at the changed cells and those neighbours.
  dirty_.clear();
  for (const auto& [r, old] : changed_) {
    mark(r);
    mark(step(r, -1, 0, 0));
    mark(step(r, 1, 0, 0));
    mark(step(r, 0, -1, 0));
    mark(step(r, 0, 1, 0));
    if (!config_.horizontal_only) {
      mark(step(r, 0, 0, -1));
      mark(step(r, 0, 0, 1));
    }
  }
  for (const Ref& r : dirty_) {
    set_frontier(r, is_frontier(r));
    unmark(r);
  }
}

void FrontierMemory::note_position(const Eigen::Vector3f& position) {
  if (!initialised_ || !position.allFinite()) return;
  const auto r = static_cast<float>(config_.give_up_radius_m);
  const Eigen::Vector3i lo = spec_.cell_of(position - Eigen::Vector3f::Constant(r)).cwiseMax(0);
  const Eigen::Vector3i hi = spec_.cell_of(position + Eigen::Vector3f::Constant(r)).cwiseMin(spec_.dims - Eigen::Vector3i::Ones());
  for (int z = lo.z(); z <= hi.z(); ++z)
    for (int y = lo.y(); y <= hi.y(); ++y)
      for (int x = lo.x(); x <= hi.x(); ++x) {
        const Ref c = find({x, y, z});
        if (!c.valid()) continue;
        Block& b = blocks_.block(c.block);
        if ((b.flags[c.cell] & kFrontier) == 0 || (spec_.center_of(x, y, z) - position).norm() > r) continue;
        if (++b.near_rounds[c.cell] >= config_.give_up_rounds) give_up(c);
      }
  if (config_.view_give_up_rounds == 0) return;
  std::vector<Ref> seen_too_often;
  for (const Ref& f : frontiers_) {
    if (!in_view(position, coords(f))) continue;
    std::uint16_t& n = blocks_.block(f.block).view_rounds[f.cell];
    if (n < 60000) ++n;
    if (n >= config_.view_give_up_rounds) seen_too_often.push_back(f);
  }
  for (const Ref& f : seen_too_often) give_up(f);
}

bool FrontierMemory::in_view(const Eigen::Vector3f& position, const Eigen::Vector3i& c) const {
  const Eigen::Vector3f d = spec_.center_of(c.x(), c.y(), c.z()) - position;
  const float range = d.norm();
  if (!(range <= static_cast<float>(config_.view_range_m))) return false;
  const float half = 0.5f * spec_.resolution_m;
  if (std::abs(d.z()) - half > d.head<2>().norm() * std::tan(static_cast<float>(config_.view_half_fov_rad))) return false;
  // Line of sight: samples half a cell apart, none in an Occupied cell other than c itself.
  const int samples = static_cast<int>(std::ceil(range / half));
  for (int k = 1; k < samples; ++k) {
    const Eigen::Vector3i s = spec_.cell_of(position + d * (static_cast<float>(k) / static_cast<float>(samples)));
    if (s != c && state(find(s)) == kOccupied) return false;
  }
  return true;
}

void FrontierMemory::give_up_around(const Eigen::Vector3i& cell) {
  const Eigen::Vector3f c = spec_.center_of(cell.x(), cell.y(), cell.z());
  const auto r = static_cast<float>(config_.give_up_radius_m);
  std::vector<Ref> dead;
  for (const Ref& f : frontiers_) {
    const Eigen::Vector3i fc = coords(f);
    if (fc == cell || (spec_.center_of(fc.x(), fc.y(), fc.z()) - c).norm() <= r) dead.push_back(f);
  }
  for (const Ref& f : dead) give_up(f);
}

void FrontierMemory::note_progress(double distance_m) {
  if (!initialised_) return;
  if (!std::isfinite(distance_m) || !has_nearest_) {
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

void FrontierMemory::drop_given_up(const GridSpec& local, std::vector<std::uint8_t>& mask) const {
  if (!initialised_ || given_up_count_ == 0) return;
  if (mask.size() != local.cell_count()) throw std::invalid_argument("FrontierMemory::drop_given_up: mask size differs from the grid");
  for (int z = 0; z < local.dims.z(); ++z)
    for (int y = 0; y < local.dims.y(); ++y)
      for (int x = 0; x < local.dims.x(); ++x) {
        const std::size_t i = local.linear(x, y, z);
        if (mask[i] && given_up_at(spec_.cell_of(local.center_of(x, y, z)))) mask[i] = 0;
      }
}

std::optional<Eigen::Vector3i> FrontierMemory::nearest_frontier() const {
  if (!has_nearest_) return std::nullopt;
  return nearest_;
}

std::vector<float> FrontierMemory::distance_at(const std::vector<Eigen::Vector3f>& queries) const {
  return distance_from(frontiers_, queries, nullptr);
}

std::vector<float> FrontierMemory::distance_to(const Eigen::Vector3f& goal, const std::vector<Eigen::Vector3f>& queries) const {
  std::vector<Ref> sources;
  Eigen::Vector3i unstored;
  bool have_unstored = false;
  if (initialised_ && goal.allFinite()) {
    const Eigen::Vector3i c = spec_.cell_of(goal);
    if (spec_.in_bounds(c.x(), c.y(), c.z())) {
      const Ref r = find(c);
      if (r.valid()) {
        sources.push_back(r);
      } else {
        unstored = c;
        have_unstored = true;
      }
    }
  }
  std::vector<float> out = distance_from(sources, queries, have_unstored ? &unstored : nullptr);
  has_nearest_ = false;  // the stall rule follows frontiers, not the goal
  return out;
}

std::vector<float> FrontierMemory::distance_from(const std::vector<Ref>& sources, const std::vector<Eigen::Vector3f>& queries,
                                                 const Eigen::Vector3i* unstored_source) const {
  std::vector<float> out(queries.size(), kInf);
  has_nearest_ = false;
  if (!initialised_ || (sources.empty() && unstored_source == nullptr) || queries.empty()) return out;
  // The 26 neighbours with their edge lengths, z-, y-, then x-major (the start cells' order).
  const double res = spec_.resolution_m;
  const double step_length[4] = {0.0, res, res * std::sqrt(2.0), res * std::sqrt(3.0)};
  // Per step: its length (double, and the float the search adds), its offset in a block's cells
  // and in the region's linear index (a passable cell lies inside the region, so the offset gives
  // its linear index exactly).
  struct Step {
    int dx, dy, dz;
    double length;
    float length_f;
    int cell_offset;
    std::int64_t linear_offset;
  };
  const auto row = static_cast<std::int64_t>(spec_.dims.x());
  const std::int64_t layer = row * static_cast<std::int64_t>(spec_.dims.y());
  std::array<Step, 26> steps{};
  {
    std::size_t k = 0;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int order = std::abs(dx) + std::abs(dy) + std::abs(dz);
          if (order == 0) continue;
          steps[k++] = {dx, dy, dz, step_length[order], static_cast<float>(step_length[order]), local_index(dx, dy, dz),
                        dx + row * dy + layer * dz};
        }
  }
  auto cell = [&](const Ref& r) -> Block& { return blocks_.block(r.block); };
  // Per query: the passable cells it may start from (its own, else its passable 26-neighbours) and the
  // distance from the point's cell to each.
  std::vector<std::vector<std::pair<Ref, double>>> starts(queries.size());
  std::vector<Ref> targets;
  for (std::size_t q = 0; q < queries.size(); ++q) {
    if (!queries[q].allFinite()) continue;
    const Eigen::Vector3i c = spec_.cell_of(queries[q]);
    if (!spec_.in_bounds(c.x(), c.y(), c.z())) continue;
    const Ref i = find(c);
    if (passable(state(i))) {
      starts[q].emplace_back(i, 0.0);
    } else {
      for (const Step& st : steps) {
        const Eigen::Vector3i n = c + Eigen::Vector3i(st.dx, st.dy, st.dz);
        if (!spec_.in_bounds(n.x(), n.y(), n.z())) continue;
        const Ref j = i.valid() ? step(i, st.dx, st.dy, st.dz) : find(n);
        if (passable(state(j))) starts[q].emplace_back(j, st.length);
      }
    }
    for (const auto& s : starts[q]) {
      std::uint8_t& f = cell(s.first).flags[s.first.cell];
      if ((f & kTarget) == 0) targets.push_back(s.first);
      f |= kTarget;
    }
  }
  if (targets.empty()) return out;

  // A* from the sources through passable cells, stopped once every target is settled: the key is
  // the distance plus a lower bound on what is left, h(v) = max(0, |v - c| - r) for the ball (c, r)
  // around the targets (edges cost at least their Euclidean length, so h is consistent). Frontiers
  // and cells farther from the targets than their distance are never expanded, so the cost follows
  // the neighbourhood of the vehicle, not the explored map. h is scaled by 1 - 1e-3 so that the
  // float sums of the distances cannot break consistency. The blocks' dist (+inf) and kTarget
  // (clear) are restored after for the cells reached and the targets.
  touched_.clear();
  const auto wall_factor = static_cast<float>(config_.wall_cost_factor);
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const Ref& t : targets) centre += coords(t).cast<double>();
  centre /= static_cast<double>(targets.size());
  double radius_cells = 0.0;
  for (const Ref& t : targets) radius_cells = std::max(radius_cells, (coords(t).cast<double>() - centre).norm());
  const double h_scale = (1.0 - 1e-3) * res;
  auto lower_bound = [&](const Eigen::Vector3i& c) { return h_scale * std::max(0.0, (c.cast<double>() - centre).norm() - radius_cells); };
  MonotoneQueue<Entry>& queue = queue_;
  queue.clear();
  auto linear = [&](const Eigen::Vector3i& c) { return static_cast<std::uint64_t>(spec_.linear(c.x(), c.y(), c.z())); };
  // Relaxes cell j at coarse coordinates c (linear index lin) from a cell at distance d.
  auto relax = [&](const Ref& j, const Eigen::Vector3i& c, std::uint64_t lin, float d, float length, std::uint32_t source) {
    if (!j.valid()) return;
    Block& b = cell(j);
    if (!passable(b.state[j.cell])) return;
    const float nd = d + ((b.flags[j.cell] & kNearWall) ? length * wall_factor : length);
    if (nd < b.dist[j.cell]) {
      if (b.dist[j.cell] == kInf) touched_.push_back(j);
      b.dist[j.cell] = nd;
      b.source[j.cell] = source;
      queue.push(static_cast<double>(nd) + lower_bound(c), lin, Entry{nd, j});
    }
  };
  for (std::size_t k = 0; k < sources.size(); ++k) {
    const Ref& f = sources[k];
    cell(f).dist[f.cell] = 0.0f;
    cell(f).source[f.cell] = static_cast<std::uint32_t>(k);
    touched_.push_back(f);
    const Eigen::Vector3i c = coords(f);
    queue.push(lower_bound(c), linear(c), Entry{0.0f, f});
  }
  if (unstored_source != nullptr) {  // a source in unobserved space: its neighbours, as its pop would
    const Eigen::Vector3i& c = *unstored_source;
    for (const Step& st : steps) {
      const Eigen::Vector3i n = c + Eigen::Vector3i(st.dx, st.dy, st.dz);
      const Ref j = find(n);
      if (j.valid()) relax(j, n, linear(n), 0.0f, st.length_f, 0);
    }
  }
  std::size_t unsettled = targets.size();
  constexpr int m = kBlockEdge - 1;
  while (!queue.empty()) {
    const auto item = queue.pop();
    const Entry top = item.value;
    Block& b = cell(top.ref);
    if (top.d > b.dist[top.ref.cell]) continue;
    if (b.flags[top.ref.cell] & kTarget) {  // settled: cleared so that a target counts once
      b.flags[top.ref.cell] = static_cast<std::uint8_t>(b.flags[top.ref.cell] & ~kTarget);
      if (--unsettled == 0) break;
    }
    const std::uint32_t source = b.source[top.ref.cell];
    const Eigen::Vector3i c = coords(top.ref);
    const int l = static_cast<int>(top.ref.cell);
    const int lx = l & m, ly = (l >> kBlockEdgeLog2) & m, lz = l >> (2 * kBlockEdgeLog2);
    // Away from the block's faces all 26 neighbours are in the same block.
    const bool interior = lx > 0 && lx < m && ly > 0 && ly < m && lz > 0 && lz < m;
    for (const Step& st : steps) {
      const Ref j = interior ? Ref{top.ref.block, static_cast<std::uint32_t>(l + st.cell_offset)} : step(top.ref, st.dx, st.dy, st.dz);
      relax(j, c + Eigen::Vector3i(st.dx, st.dy, st.dz), item.tie + static_cast<std::uint64_t>(st.linear_offset), top.d,
            st.length_f, source);
    }
  }
  for (const Ref& t : targets) cell(t).flags[t.cell] = static_cast<std::uint8_t>(cell(t).flags[t.cell] & ~kTarget);
  for (std::size_t q = 0; q < queries.size(); ++q) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& [r, offset] : starts[q]) {
      const Block& b = cell(r);
      if (static_cast<double>(b.dist[r.cell]) + offset < best) {
        best = static_cast<double>(b.dist[r.cell]) + offset;
        if (q == 0) {
          has_nearest_ = true;
          nearest_ = unstored_source != nullptr && sources.empty() ? *unstored_source : coords(sources[b.source[r.cell]]);
        }
      }
    }
    out[q] = static_cast<float>(best);
  }
  for (const Ref& r : touched_) cell(r).dist[r.cell] = kInf;
  return out;
}

}  // namespace gmmx::planner
