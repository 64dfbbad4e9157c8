#pragma once
// The GMM map (Section IV-B): keyframes {id, t, T_W_S, occupied G, free F, support sizes}, the
// keyframe policy, a KD-tree over every component mean, and the submap query that feeds the local
// grid's reconstruction (Fig. 4).
//
// Keyframe policy (Sec. IV-B, last paragraph): a scan becomes a keyframe only if no stored keyframe
// origin lies in the axis-aligned box of half-lengths (hx, hy, hz) = (2, 2, 1) m around its sensor
// origin.
//
// submap(boxes): the components whose samples can fall in the boxes, grouped by keyframe with the
// keyframe's sensor origin:
//  1. candidates: either (SubmapCandidates::KdTree, the paper's) a radius query on the KD-tree of means around each box centre, of radius
//     |box half-diagonal| + query_radius_factor * r_max_m (the paper's 2 r_max, taken from the box
//     surface rather than its centre so a box of any size is covered), or (KeyframeOrigins, the
//     default) every component of the keyframes whose origin lies within their farthest mean's
//     distance of a box;
//  2. the ray-box test (runtime/ray_box.h) of the segment from the keyframe's sensor origin to each
//     candidate mean against the boxes grown by box_margin_m: a component is kept iff its segment
//     meets a box. The ray tracing of a sample only changes cells on its segment to the origin,
//     which this test approximates by the segment to the component's mean.
// Step 1 is exact for the components of step 2 whose segment is shorter than
// query_radius_factor * r_max_m (a segment meeting the box has its mean within its length of the
// box); occupied means lie within r_max of their origin and free ones at most at r_max, so with the
// default factor 2 nothing is lost.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/keyframe.h"
#include "pipeline/sensor_model.h"
#include "pipeline/types.h"

namespace gmmx {

namespace rt {
class Runtime;
}

/// How submap() finds the candidate components that the ray-box test then decides.
enum class SubmapCandidates {
  /// The paper's: KD-tree radius query on the means, radius |box half-diagonal| + 2 r_max.
  KdTree,
  /// Keyframes whose sensor origin lies within its farthest component mean's distance of a box
  /// (grown by box_margin_m): all their components. Exact (a segment origin -> mean that meets a
  /// box has its origin within its length of the box), so the result equals the brute-force scan;
  /// it costs one point-box distance per keyframe instead of a KD query returning every mean
  /// within 2 r_max, which is faster on dense maps (bench/bench_map.cpp).
  KeyframeOrigins,
};

struct GmmMapConfig {
  /// Half-lengths of the keyframe box around the sensor origin, m (paper Sec. IV-B: hx = hy = 2,
  /// hz = 1).
  Eigen::Vector3d keyframe_half_extent_m{2.0, 2.0, 1.0};
  /// Submap radius query: this many r_max beyond the box (paper: 2 r_max).
  double query_radius_factor = 2.0;
  /// Boxes are grown by this much for the ray-box test, m. The paper tests the segment to the mean
  /// only (0); a component whose mean lies just outside a box still puts samples inside it, so the
  /// default adds 0.2 m (one default grid cell, about one standard deviation of a surface
  /// component's spread across the surface).
  float box_margin_m = 0.2f;
  /// Candidate search of submap(). Both give the same submap (the brute-force result, tested); the
  /// keyframe-origin filter is the default: one point-box distance per keyframe costs far less than
  /// the paper's KD-tree query on large maps (bench/bench_map.cpp).
  SubmapCandidates candidates = SubmapCandidates::KeyframeOrigins;

  /// Throws std::invalid_argument on negative/non-finite values.
  void validate(const std::string& path = "GmmMapConfig") const;
};

/// The components of one keyframe selected by a submap query.
struct SubmapKeyframe {
  std::size_t keyframe_index = 0;  ///< into GmmMap::keyframes()
  std::uint64_t id = 0;
  Eigen::Vector3d origin_W = Eigen::Vector3d::Zero();  ///< the keyframe's sensor origin
  Gmm occupied;  ///< selected components of G; support = the keyframe's N_o
  Gmm free;      ///< selected components of F; support = the keyframe's N_f
  std::vector<std::uint32_t> occupied_index;  ///< their indices in the keyframe's G
  std::vector<std::uint32_t> free_index;      ///< their indices in the keyframe's F
};

struct Submap {
  std::vector<SubmapKeyframe> keyframes;  ///< ascending keyframe index; only keyframes with a selected component
  std::size_t component_count() const;
};

class GmmMap {
 public:
  /// sensor.r_max_m sets the submap query's reach (query_radius_factor r_max); a map loaded from a
  /// file takes the default model, the one gmmx maps are made with.
  explicit GmmMap(const GmmMapConfig& config = {}, const SensorModel& sensor = {});
  ~GmmMap();
  GmmMap(GmmMap&&) noexcept;
  GmmMap& operator=(GmmMap&&) noexcept;
  GmmMap(const GmmMap&) = delete;
  GmmMap& operator=(const GmmMap&) = delete;

  const GmmMapConfig& config() const { return config_; }

  /// The keyframe policy: true iff no stored keyframe origin lies in the closed box of half-lengths
  /// keyframe_half_extent_m around position_W.
  bool is_new_keyframe(const Eigen::Vector3d& position_W) const;
  bool is_new_keyframe(const Pose& T_W_S) const { return is_new_keyframe(Eigen::Vector3d(T_W_S.translation())); }

  /// Stores a keyframe (whatever the policy says: callers decide with is_new_keyframe) and adds its
  /// means to the KD-tree. Returns its index. Throws std::invalid_argument on a non-finite pose or
  /// mean, or a duplicate id.
  std::size_t add(Keyframe keyframe);

  const std::vector<Keyframe>& keyframes() const { return keyframes_; }
  std::size_t size() const { return keyframes_.size(); }
  bool empty() const { return keyframes_.empty(); }
  /// Occupied plus free components over all keyframes.
  std::size_t component_count() const;

  /// The components relevant to the boxes (see the top of this file). Empty boxes are ignored; at
  /// most rt::kMaxRayBoxes boxes.
  Submap submap(rt::Runtime& runtime, std::span<const Box> boxes) const;

  /// Step 1 of submap alone: global component indices (occupied and free of every keyframe in
  /// order) whose mean lies within the query radius of some box, ascending. For tests and tools.
  std::vector<std::uint32_t> radius_candidates(std::span<const Box> boxes) const;
  /// The same for SubmapCandidates::KeyframeOrigins: every component of each keyframe whose origin
  /// lies within its reach (farthest mean) of a box grown by box_margin_m, ascending.
  std::vector<std::uint32_t> keyframe_candidates(std::span<const Box> boxes) const;

  /// Global component index g -> (keyframe index, free?, index in that GMM).
  struct ComponentRef {
    std::uint32_t keyframe = 0;
    std::uint32_t component = 0;
    bool free = false;
  };
  const ComponentRef& component_ref(std::uint32_t g) const { return refs_[g]; }

 private:
  struct Index;  // nanoflann, kept out of the header
  GmmMapConfig config_;
  SensorModel sensor_;
  std::vector<Keyframe> keyframes_;
  std::vector<ComponentRef> refs_;
  std::vector<std::uint32_t> first_component_;  ///< per keyframe: its first global component index
  std::vector<float> reach_m_;                  ///< per keyframe: largest |mean - origin|
  std::unique_ptr<Index> index_;
};

}  // namespace gmmx
