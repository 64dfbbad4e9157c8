// The GMM map: keyframes, KD-tree over means, submap queries (see gmm_map.h).
#include "pipeline/map/gmm_map.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <unordered_set>

// nanoflann 1.4.2's dynamic index copies KD-trees whose root_bbox GCC 12 cannot prove initialised
// (it is, before any use); the middle-end warning fires at the inlined copies in this file.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <nanoflann.hpp>

#include "pipeline/field_check.h"
#include "runtime/ray_box.h"

namespace gmmx {

void GmmMapConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.non_negative("keyframe_half_extent_m", keyframe_half_extent_m);
  f.non_negative("query_radius_factor", query_radius_factor);
  f.non_negative("box_margin_m", box_margin_m);
}

std::size_t Submap::component_count() const {
  std::size_t n = 0;
  for (const auto& k : keyframes) n += k.occupied.size() + k.free.size();
  return n;
}

// nanoflann dataset adaptor over the flat mean array (3 floats per component).
struct GmmMap::Index {
  struct Cloud {
    std::vector<float> xyz;
    std::size_t kdtree_get_point_count() const { return xyz.size() / 3; }
    float kdtree_get_pt(std::size_t i, std::size_t d) const { return xyz[3 * i + d]; }
    template <class B>
    bool kdtree_get_bbox(B&) const {
      return false;
    }
  };
  using Tree = nanoflann::KDTreeSingleIndexDynamicAdaptor<nanoflann::L2_Simple_Adaptor<float, Cloud>, Cloud, 3, std::uint32_t>;

  Cloud cloud;
  // Leaf size 16: a good balance of depth and scan cost for radius queries returning thousands.
  Tree tree{3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16)};
};

GmmMap::GmmMap(const GmmMapConfig& config, const SensorModel& sensor)
    : config_(config), sensor_(sensor), index_(std::make_unique<Index>()) {
  config_.validate();
  sensor_.validate();
}
GmmMap::~GmmMap() = default;
GmmMap::GmmMap(GmmMap&&) noexcept = default;
GmmMap& GmmMap::operator=(GmmMap&&) noexcept = default;

bool GmmMap::is_new_keyframe(const Eigen::Vector3d& p) const {
  if (!p.allFinite()) throw std::invalid_argument("GmmMap::is_new_keyframe: non-finite position");
  const Eigen::Vector3d& h = config_.keyframe_half_extent_m;
  for (const auto& k : keyframes_) {
    const Eigen::Vector3d d = (k.T_W_S.translation() - p).cwiseAbs();
    if (d.x() <= h.x() && d.y() <= h.y() && d.z() <= h.z()) return false;
  }
  return true;
}

std::size_t GmmMap::component_count() const { return refs_.size(); }

std::size_t GmmMap::add(Keyframe keyframe) {
  if (!keyframe.T_W_S.matrix().allFinite()) throw std::invalid_argument("GmmMap::add: non-finite pose");
  for (const auto& k : keyframes_)
    if (k.id == keyframe.id) throw std::invalid_argument("GmmMap::add: duplicate keyframe id " + std::to_string(keyframe.id));
  const std::size_t added = keyframe.occupied.size() + keyframe.free.size();
  if (refs_.size() + added > 0xffffffffu) throw std::invalid_argument("GmmMap::add: more than 2^32 - 1 components");
  for (const Gmm* g : {&keyframe.occupied, &keyframe.free})
    for (const auto& c : g->components)
      if (!std::isfinite(c.mean[0]) || !std::isfinite(c.mean[1]) || !std::isfinite(c.mean[2]))
        throw std::invalid_argument("GmmMap::add: non-finite component mean in keyframe " + std::to_string(keyframe.id));
  const auto kf = static_cast<std::uint32_t>(keyframes_.size());
  const auto first = static_cast<std::uint32_t>(refs_.size());
  for (int f = 0; f < 2; ++f) {
    const Gmm& g = f ? keyframe.free : keyframe.occupied;
    for (std::size_t m = 0; m < g.size(); ++m) {
      refs_.push_back({kf, static_cast<std::uint32_t>(m), f == 1});
      index_->cloud.xyz.insert(index_->cloud.xyz.end(), g.components[m].mean, g.components[m].mean + 3);
    }
  }
  double reach = 0.0;
  const Eigen::Vector3d o = keyframe.T_W_S.translation();
  for (const Gmm* g : {&keyframe.occupied, &keyframe.free})
    for (const auto& c : g->components) reach = std::max(reach, (c.mean_vec().cast<double>() - o).norm());
  first_component_.push_back(first);
  // Rounded up by a part in 1e5 so the float origin/mean of the ray-box test never fall outside.
  reach_m_.push_back(static_cast<float>(reach * (1.0 + 1e-5) + 1e-4));
  keyframes_.push_back(std::move(keyframe));
  if (added > 0) index_->tree.addPoints(first, static_cast<std::uint32_t>(refs_.size() - 1));
  return kf;
}

std::vector<std::uint32_t> GmmMap::radius_candidates(std::span<const Box> boxes) const {
  std::vector<std::uint32_t> out;
  const double reach = config_.query_radius_factor * sensor_.r_max_m + static_cast<double>(config_.box_margin_m);
  std::vector<std::pair<std::uint32_t, float>> hits;
  for (const Box& b : boxes) {
    if (b.empty() || refs_.empty()) continue;
    if (!b.min.allFinite() || !b.max.allFinite()) throw std::invalid_argument("GmmMap::submap: non-finite box");
    const Eigen::Vector3f c = 0.5f * (b.min + b.max);
    const double r = 0.5 * static_cast<double>(b.size().norm()) + reach;
    // nanoflann's L2 radius is squared; the result set keeps dist < radius, so nudge it up by one part
    // in 1e6 to keep means at exactly the radius (the brute-force definition uses <=).
    const auto r2 = static_cast<float>(r * r * (1.0 + 1e-6));
    nanoflann::RadiusResultSet<float, std::uint32_t> set(r2, hits);
    index_->tree.findNeighbors(set, c.data(), nanoflann::SearchParams());
    for (const auto& [i, d] : hits) out.push_back(i);
  }
  // Ascending and unique. With one box the hits are already unique: a sort is enough; with several,
  // a visited bitmap over all components (a linear pass of ~N / 8 bytes) avoids sorting duplicates.
  if (boxes.size() > 1 && out.size() > refs_.size() / 16) {
    std::vector<std::uint8_t> seen(refs_.size(), 0);
    for (const auto i : out) seen[i] = 1;
    out.clear();
    for (std::uint32_t i = 0; i < seen.size(); ++i)
      if (seen[i]) out.push_back(i);
    return out;
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::vector<std::uint32_t> GmmMap::keyframe_candidates(std::span<const Box> boxes) const {
  std::vector<std::uint32_t> out;
  const float m = config_.box_margin_m;
  for (std::size_t k = 0; k < keyframes_.size(); ++k) {
    const Eigen::Vector3f o = keyframes_[k].T_W_S.translation().cast<float>();
    bool near = false;
    for (const Box& b : boxes) {
      if (b.empty()) continue;
      if (!b.min.allFinite() || !b.max.allFinite()) throw std::invalid_argument("GmmMap::submap: non-finite box");
      const Eigen::Vector3f lo = b.min.array() - m, hi = b.max.array() + m;
      const Eigen::Vector3f d = (lo - o).cwiseMax(o - hi).cwiseMax(Eigen::Vector3f::Zero());
      if (d.norm() <= reach_m_[k]) {
        near = true;
        break;
      }
    }
    if (!near) continue;
    const std::uint32_t end = k + 1 < keyframes_.size() ? first_component_[k + 1] : static_cast<std::uint32_t>(refs_.size());
    for (std::uint32_t g = first_component_[k]; g < end; ++g) out.push_back(g);
  }
  return out;
}

Submap GmmMap::submap(rt::Runtime& runtime, std::span<const Box> boxes) const {
  std::vector<float> box_m;
  for (const Box& b : boxes) {
    if (b.empty()) continue;
    const float m = config_.box_margin_m;
    box_m.insert(box_m.end(), {b.min.x() - m, b.min.y() - m, b.min.z() - m, b.max.x() + m, b.max.y() + m, b.max.z() + m});
  }
  if (box_m.size() / 6 > rt::kMaxRayBoxes)
    throw std::invalid_argument("GmmMap::submap: at most " + std::to_string(rt::kMaxRayBoxes) + " boxes");
  Submap out;
  if (box_m.empty()) return out;
  const auto cand =
      config_.candidates == SubmapCandidates::KdTree ? radius_candidates(boxes) : keyframe_candidates(boxes);
  if (cand.empty()) return out;

  // Segments keyframe origin -> mean, grouped by keyframe (candidates ascend, and so do keyframes).
  std::vector<float> origins, ends;
  std::vector<std::uint32_t> groups{0};
  ends.reserve(3 * cand.size());
  std::uint32_t current = refs_[cand.front()].keyframe;
  const auto push_origin = [&](std::uint32_t k) {
    const Eigen::Vector3d o = keyframes_[k].T_W_S.translation();
    origins.insert(origins.end(), {static_cast<float>(o.x()), static_cast<float>(o.y()), static_cast<float>(o.z())});
  };
  push_origin(current);
  for (std::size_t i = 0; i < cand.size(); ++i) {
    const auto g = cand[i];
    if (refs_[g].keyframe != current) {
      groups.push_back(static_cast<std::uint32_t>(i));
      current = refs_[g].keyframe;
      push_origin(current);
    }
    const float* m = &index_->cloud.xyz[3 * std::size_t{g}];
    ends.insert(ends.end(), m, m + 3);
  }
  groups.push_back(static_cast<std::uint32_t>(cand.size()));
  std::vector<std::uint32_t> masks(cand.size());
  rt::ray_box(runtime, rt::RayBoxBatch{origins, ends, groups, box_m}, masks);

  SubmapKeyframe* sk = nullptr;
  for (std::size_t i = 0; i < cand.size(); ++i) {
    if (!masks[i]) continue;
    const auto& ref = refs_[cand[i]];
    if (!sk || sk->keyframe_index != ref.keyframe) {
      const Keyframe& k = keyframes_[ref.keyframe];
      out.keyframes.emplace_back();
      sk = &out.keyframes.back();
      sk->keyframe_index = ref.keyframe;
      sk->id = k.id;
      sk->origin_W = k.T_W_S.translation();
      sk->occupied.support = k.occupied.support;
      sk->free.support = k.free.support;
    }
    const Keyframe& k = keyframes_[ref.keyframe];
    if (ref.free) {
      sk->free.components.push_back(k.free.components[ref.component]);
      sk->free_index.push_back(ref.component);
    } else {
      sk->occupied.components.push_back(k.occupied.components[ref.component]);
      sk->occupied_index.push_back(ref.component);
    }
  }
  return out;
}

}  // namespace gmmx
