#include "pipeline/sim/ground_truth.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace gmmx::sim {

bool triangle_box_overlap(const Eigen::Vector3f& center, const Eigen::Vector3f& half, const Eigen::Vector3f& a,
                          const Eigen::Vector3f& b, const Eigen::Vector3f& c) {
  const Eigen::Vector3f v0 = a - center, v1 = b - center, v2 = c - center;
  // 1. The box's face normals: the triangle's bounds against the box.
  for (int k = 0; k < 3; ++k) {
    if (std::min({v0[k], v1[k], v2[k]}) > half[k] || std::max({v0[k], v1[k], v2[k]}) < -half[k]) return false;
  }
  // 2. The triangle's plane.
  const Eigen::Vector3f e0 = v1 - v0, e1 = v2 - v1, e2 = v0 - v2;
  const Eigen::Vector3f n = e0.cross(e1);
  if (std::abs(n.dot(v0)) > half.dot(n.cwiseAbs())) return false;
  // 3. The nine cross products of box axes and triangle edges.
  const Eigen::Vector3f edges[3] = {e0, e1, e2};
  for (const auto& e : edges)
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f axis = Eigen::Vector3f::Unit(k).cross(e);
      const float p0 = axis.dot(v0), p1 = axis.dot(v1), p2 = axis.dot(v2);
      const float r = half.dot(axis.cwiseAbs());
      if (std::min({p0, p1, p2}) > r || std::max({p0, p1, p2}) < -r) return false;
    }
  return true;
}

MeshVoxels::MeshVoxels(const TriangleMesh& mesh, const Box& box, float resolution_m) {
  if (box.empty() || !(resolution_m > 0.0f) || !std::isfinite(resolution_m) || !box.min.allFinite() ||
      !box.max.allFinite())
    throw std::invalid_argument("MeshVoxels: need a non-empty finite box and a positive resolution");
  spec_.origin_m = box.min;
  spec_.resolution_m = resolution_m;
  const Eigen::Vector3f n = (box.size() / resolution_m).array().ceil();
  if (n.cast<double>().prod() > double(1u << 31))
    throw std::invalid_argument("MeshVoxels: more than 2^31 cells; use a coarser resolution or a smaller box");
  spec_.dims = n.cast<int>().cwiseMax(1);
  cls_.assign(spec_.cell_count(), static_cast<std::uint8_t>(CellClass::Unknown));
  mesh.validate("MeshVoxels mesh");
  // Cells are tested slightly enlarged (by 1e-4 of the resolution): a surface lying exactly on a
  // cell face then marks the cells on both sides instead of possibly neither after rounding of the
  // cell centres, so the occupied cells always form a closed barrier for the flood fill.
  // The candidates are the cells that the triangle's bounding box, grown by the same margin, meets
  // (both cells of a face the triangle lies on).
  const Eigen::Vector3f half = Eigen::Vector3f::Constant(0.5f * resolution_m * (1.0f + 1e-4f));
  const Eigen::Vector3f margin = Eigen::Vector3f::Constant(0.5f * resolution_m * 1e-4f);
  for (Eigen::Index t = 0; t < mesh.triangles.cols(); ++t) {
    const Eigen::Vector3f a = mesh.vertices.col(mesh.triangles(0, t));
    const Eigen::Vector3f b = mesh.vertices.col(mesh.triangles(1, t));
    const Eigen::Vector3f c = mesh.vertices.col(mesh.triangles(2, t));
    const Eigen::Vector3f lo = a.cwiseMin(b).cwiseMin(c) - margin, hi = a.cwiseMax(b).cwiseMax(c) + margin;
    Eigen::Vector3i i0 = spec_.cell_of(lo), i1 = spec_.cell_of(hi);
    bool outside = false;
    for (int k = 0; k < 3; ++k) {
      i0[k] = std::max(i0[k], 0);
      i1[k] = std::min(i1[k], spec_.dims[k] - 1);
      outside = outside || i0[k] > i1[k];
    }
    if (outside) continue;
    for (int z = i0.z(); z <= i1.z(); ++z)
      for (int y = i0.y(); y <= i1.y(); ++y)
        for (int x = i0.x(); x <= i1.x(); ++x) {
          auto& cell = cls_[spec_.linear(x, y, z)];
          if (cell == static_cast<std::uint8_t>(CellClass::Occupied)) continue;
          if (triangle_box_overlap(spec_.center_of(x, y, z), half, a, b, c))
            cell = static_cast<std::uint8_t>(CellClass::Occupied);
        }
  }
  sync_view_arrays();
}

std::size_t MeshVoxels::fill_free(const std::vector<Eigen::Vector3f>& seeds) {
  std::vector<std::uint32_t> stack;
  auto push = [&](int x, int y, int z) {
    if (!spec_.in_bounds(x, y, z)) return;
    auto& c = cls_[spec_.linear(x, y, z)];
    if (c != static_cast<std::uint8_t>(CellClass::Unknown)) return;
    c = static_cast<std::uint8_t>(CellClass::Free);
    stack.push_back(static_cast<std::uint32_t>(spec_.linear(x, y, z)));
  };
  for (const auto& s : seeds) {
    if (!s.allFinite()) continue;
    const Eigen::Vector3i c = spec_.cell_of(s);
    push(c.x(), c.y(), c.z());
  }
  const std::size_t nx = static_cast<std::size_t>(spec_.dims.x()), nxy = nx * static_cast<std::size_t>(spec_.dims.y());
  while (!stack.empty()) {
    const std::size_t i = stack.back();
    stack.pop_back();
    const int z = static_cast<int>(i / nxy), y = static_cast<int>((i % nxy) / nx), x = static_cast<int>(i % nx);
    push(x - 1, y, z);
    push(x + 1, y, z);
    push(x, y - 1, z);
    push(x, y + 1, z);
    push(x, y, z - 1);
    push(x, y, z + 1);
  }
  sync_view_arrays();
  return count(CellClass::Free);
}

CellClass MeshVoxels::at(const Eigen::Vector3f& p) const {
  const Eigen::Vector3i c = spec_.cell_of(p);
  if (!spec_.in_bounds(c.x(), c.y(), c.z())) return CellClass::Unknown;
  return at(spec_.linear(c.x(), c.y(), c.z()));
}

std::size_t MeshVoxels::count(CellClass c) const {
  return static_cast<std::size_t>(std::count(cls_.begin(), cls_.end(), static_cast<std::uint8_t>(c)));
}

bool MeshVoxels::free_touches_border() const {
  const Eigen::Vector3i d = spec_.dims;
  for (int z = 0; z < d.z(); ++z)
    for (int y = 0; y < d.y(); ++y)
      for (int x = 0; x < d.x(); ++x) {
        const bool border = x == 0 || y == 0 || z == 0 || x == d.x() - 1 || y == d.y() - 1 || z == d.z() - 1;
        if (border && at(spec_.linear(x, y, z)) == CellClass::Free) return true;
      }
  return false;
}

void MeshVoxels::sync_view_arrays() {
  // Occupied and Free as confidently known cells (p = 1 / (1 + e^-+10), about 0.99995 / 0.00005).
  constexpr float kKnownLogOdds = 10.0f;
  log_odds_.assign(cls_.size(), 0.0f);
  observed_.assign(cls_.size(), 0);
  for (std::size_t i = 0; i < cls_.size(); ++i) {
    if (cls_[i] == static_cast<std::uint8_t>(CellClass::Unknown)) continue;
    observed_[i] = 1;
    log_odds_[i] = cls_[i] == static_cast<std::uint8_t>(CellClass::Occupied) ? kKnownLogOdds : -kKnownLogOdds;
  }
}

GridView MeshVoxels::view() const {
  GridView v;
  v.spec = spec_;
  v.log_odds = log_odds_.data();
  v.observed = observed_.data();
  return v;
}

}  // namespace gmmx::sim
