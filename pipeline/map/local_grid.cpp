#include "pipeline/map/local_grid.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include "pipeline/field_check.h"
#include "pipeline/io/input_limits.h"
#include "runtime/runtime.h"

namespace gmmx {

Eigen::Vector3i LocalGridConfig::dims() const {
  Eigen::Vector3i d;
  for (int a = 0; a < 3; ++a) {
    d[a] = std::max(1, static_cast<int>(std::lround(static_cast<double>(size_m[a]) / static_cast<double>(resolution_m))));
  }
  return d;
}

void LocalGridConfig::validate_lattice(const std::string& path) const {
  const FieldCheck f(path);
  f.positive("resolution_m", resolution_m);
  f.finite("lattice_anchor_m", lattice_anchor_m);
}

void LocalGridConfig::validate(const std::string& path) const {
  validate_lattice(path);
  const FieldCheck f(path);
  f.positive("size_m", size_m);
  const double cells = static_cast<double>(size_m.x() / resolution_m) * static_cast<double>(size_m.y() / resolution_m) *
                       static_cast<double>(size_m.z() / resolution_m);
  if (cells > static_cast<double>(std::numeric_limits<std::int32_t>::max()))
    f.fail("size_m", "holds " + io::short_number(cells) + " cells at resolution_m = " + io::short_number(resolution_m) +
                         ", more than 2^31 - 1");
}

namespace {

Eigen::Vector3i floor_key(const Eigen::Vector3f& p, const Eigen::Vector3f& anchor, float res) {
  Eigen::Vector3i k;
  for (int a = 0; a < 3; ++a) {
    const double v = std::floor((static_cast<double>(p[a]) - static_cast<double>(anchor[a])) / static_cast<double>(res));
    if (!(std::abs(v) < 1.0e9)) throw std::invalid_argument("LocalGrid: position too far from the lattice anchor");
    k[a] = static_cast<int>(v);
  }
  return k;
}

}  // namespace

LocalGrid::LocalGrid(const LocalGridConfig& config, const SensorModel& sensor, const Eigen::Vector3i& dims,
                     const Eigen::Vector3i& origin_key)
    : config_(config), sensor_(sensor), origin_key_(origin_key) {
  config_.validate_lattice();
  sensor_.validate();
  if ((dims.array() < 1).any()) throw std::invalid_argument("LocalGrid: dims must be >= 1");
  if (static_cast<double>(dims.x()) * dims.y() * dims.z() > static_cast<double>(std::numeric_limits<std::int32_t>::max())) {
    throw std::invalid_argument("LocalGrid: more than 2^31 - 1 cells");
  }
  params_ = sensor_.log_odds_params();
  occupied_threshold_ = sensor_.occupied_threshold_log_odds();
  spec_.dims = dims;
  spec_.resolution_m = config_.resolution_m;
  update_spec();
  log_odds_.assign(spec_.cell_count(), 0.0f);
  observed_.assign(spec_.cell_count(), 0);
}

LocalGrid::LocalGrid(const LocalGridConfig& config, const SensorModel& sensor, const Eigen::Vector3d& center_W)
    : LocalGrid(config, sensor, (config.validate(), config.dims()), Eigen::Vector3i::Zero()) {
  if (!center_W.allFinite()) throw std::invalid_argument("LocalGrid: non-finite centre");
  origin_key_ = floor_key(center_W.cast<float>(), config_.lattice_anchor_m, config_.resolution_m) - spec_.dims / 2;
  update_spec();
}

LocalGrid LocalGrid::covering(const Box& box, const LocalGridConfig& config, const SensorModel& sensor) {
  config.validate_lattice();
  if (!box.min.allFinite() || !box.max.allFinite() || box.empty()) {
    throw std::invalid_argument("LocalGrid::covering: box must be finite and non-empty");
  }
  const Eigen::Vector3i lo = floor_key(box.min, config.lattice_anchor_m, config.resolution_m);
  Eigen::Vector3i hi;
  for (int a = 0; a < 3; ++a) {
    hi[a] = static_cast<int>(std::ceil((static_cast<double>(box.max[a]) - static_cast<double>(config.lattice_anchor_m[a])) /
                                         static_cast<double>(config.resolution_m)));
    hi[a] = std::max(hi[a], lo[a] + 1);
  }
  return LocalGrid(config, sensor, hi - lo, lo);
}

void LocalGrid::update_spec() {
  spec_.origin_m = config_.lattice_anchor_m + config_.resolution_m * origin_key_.cast<float>();
}


GridView LocalGrid::view() const {
  return GridView{spec_, log_odds_.data(), observed_.data(), occupied_threshold_};
}

Eigen::Vector3i LocalGrid::key_of(const Eigen::Vector3f& p_W) const {
  return floor_key(p_W, config_.lattice_anchor_m, config_.resolution_m);
}

Box LocalGrid::world_box(const CellBox& cells) const {
  Box b;
  b.min = spec_.origin_m + spec_.resolution_m * cells.lo.cast<float>();
  b.max = spec_.origin_m + spec_.resolution_m * cells.hi.cast<float>();
  return b;
}

std::vector<CellBox> box_difference(const CellBox& b_new, const CellBox& b_old) {
  std::vector<CellBox> out;
  if (b_new.empty()) return out;
  const Eigen::Vector3i ilo = b_new.lo.cwiseMax(b_old.lo);  // intersection, per axis
  const Eigen::Vector3i ihi = b_new.hi.cwiseMin(b_old.hi);
  // Region still unconstrained on the axes already handled: b_new on later axes, the intersection on
  // earlier ones.
  if ((ilo.array() >= ihi.array()).any()) {  // disjoint boxes: all of b_new is new, as one box
    out.push_back(b_new);
    return out;
  }
  CellBox base = b_new;
  for (int a = 0; a < 3; ++a) {
    if (b_new.lo[a] < ilo[a]) {  // the slab below the overlap
      CellBox s = base;
      s.hi[a] = ilo[a];
      out.push_back(s);
    }
    if (ihi[a] < b_new.hi[a]) {  // the slab above the overlap
      CellBox s = base;
      s.lo[a] = ihi[a];
      out.push_back(s);
    }
    base.lo[a] = ilo[a];
    base.hi[a] = ihi[a];
  }
  return out;
}

std::vector<NovelBox> LocalGrid::recenter(const Eigen::Vector3d& position_W) {
  if (!position_W.allFinite()) throw std::invalid_argument("LocalGrid::recenter: non-finite position");
  const Eigen::Vector3i new_key = key_of(position_W.cast<float>()) - spec_.dims / 2;
  std::vector<NovelBox> out;
  if (new_key == origin_key_) return out;
  const Eigen::Vector3i dims = spec_.dims;
  const CellBox old_keys{origin_key_, origin_key_ + dims};
  const CellBox new_keys{new_key, new_key + dims};

  // Keep the overlap in place: a whole-cell shift is one constant offset D in the linear layout
  // (cell c of the new grid is cell c + shift of the old one, linear index + D), so one memmove of
  // the arrays by D puts every overlap cell where it belongs. Everything else, which is exactly
  // b_{t+1} \ b_t, holds stale cells afterwards and is reset below.
  const Eigen::Vector3i shift = new_key - origin_key_;
  const bool overlap = (shift.array().abs() < dims.array()).all();
  if (overlap) {
    const std::ptrdiff_t D = static_cast<std::ptrdiff_t>(shift.x()) +
                             static_cast<std::ptrdiff_t>(dims.x()) *
                                 (static_cast<std::ptrdiff_t>(shift.y()) + static_cast<std::ptrdiff_t>(dims.y()) * shift.z());
    const std::size_t n = spec_.cell_count() - static_cast<std::size_t>(D < 0 ? -D : D);
    const std::size_t src = D > 0 ? static_cast<std::size_t>(D) : 0, dst = D < 0 ? static_cast<std::size_t>(-D) : 0;
    std::memmove(log_odds_.data() + dst, log_odds_.data() + src, n * sizeof(float));
    std::memmove(observed_.data() + dst, observed_.data() + src, n);
  }
  origin_key_ = new_key;
  update_spec();

  for (const CellBox& k : box_difference(new_keys, old_keys)) {
    NovelBox nb;
    nb.keys = k;
    nb.cells = CellBox{k.lo - new_key, k.hi - new_key};
    nb.world = world_box(nb.cells);
    out.push_back(nb);
  }
  if (overlap) {
    for (const NovelBox& nb : out) clear(nb.cells);
  } else {
    clear();
  }
  return out;
}

rt::RaytraceStats LocalGrid::insert(rt::Runtime& runtime, const rt::RayBatch& rays, std::span<const CellBox> boxes,
                                    float max_range_m) {
  rt::RaytraceOptions opt;
  opt.boxes = boxes;
  opt.max_range_m = max_range_m;
  marks_key0_ = origin_key_;
  marks_dims_ = spec_.dims;
  return rt::raytrace_insert(runtime, rays, spec_, arrays(), params_, opt, marks_);
}

ScanTraversal LocalGrid::last_traversal() const {
  return {marks_key0_, marks_dims_, spec_.resolution_m, marks_.data(), marks_.size()};
}

void LocalGrid::clear() {
  std::fill(log_odds_.begin(), log_odds_.end(), 0.0f);
  std::fill(observed_.begin(), observed_.end(), std::uint8_t{0});
}

void LocalGrid::clear(const CellBox& cells) {
  const Eigen::Vector3i lo = cells.lo.cwiseMax(0), hi = cells.hi.cwiseMin(spec_.dims);
  if ((hi.array() <= lo.array()).any()) return;
  const std::size_t row = static_cast<std::size_t>(hi.x() - lo.x());
  for (int z = lo.z(); z < hi.z(); ++z) {
    for (int y = lo.y(); y < hi.y(); ++y) {
      const std::size_t i = spec_.linear(lo.x(), y, z);
      std::fill_n(log_odds_.data() + i, row, 0.0f);
      std::fill_n(observed_.data() + i, row, std::uint8_t{0});
    }
  }
}

}  // namespace gmmx
