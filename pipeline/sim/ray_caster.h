#pragma once
// Ray casting and distance queries against a triangle mesh through Embree 3. The BVH is built once
// (robust traversal, so a ray hitting a shared edge of a closed mesh cannot slip through) and the
// caster is then read-only and safe to query from many threads.

#include <cstdint>
#include <limits>
#include <memory>

#include <Eigen/Core>

#include "pipeline/sim/mesh.h"
#include "runtime/thread_budget.h"

namespace gmmx::sim {

/// How batched rays are traced (the benchmark compares them on identical rays).
enum class TraceMode {
  Single,    ///< rtcIntersect1 per ray (the baseline)
  /// Packets of neighbouring rays (coherent in a scan): rtcIntersect16 where Embree traces 16 rays
  /// natively (AVX-512), else rtcIntersect8 (Embree splits a 16-ray packet on AVX2).
  Packet16,
};

class RayCaster {
 public:
  /// Builds the BVH over a copy of `mesh`'s triangles. Throws std::runtime_error if Embree fails,
  /// io::FormatError if the mesh is invalid.
  explicit RayCaster(const TriangleMesh& mesh);
  ~RayCaster();
  RayCaster(const RayCaster&) = delete;
  RayCaster& operator=(const RayCaster&) = delete;

  static constexpr float kNoHit = std::numeric_limits<float>::infinity();

  /// Distance along the unit direction `dir` from `origin` to the first hit in (t_near_m, t_far_m],
  /// or kNoHit.
  float intersect(const Eigen::Vector3f& origin, const Eigen::Vector3f& dir, float t_near_m = 0.0f,
                  float t_far_m = std::numeric_limits<float>::infinity()) const;

  /// Traces rays from one origin along the unit directions `dirs` (3 x N, world frame), writing the
  /// hit distances (kNoHit for none) to out[0..N). `budget` spreads blocks of rays over threads;
  /// nullptr traces on the calling thread. Each ray's result is independent of the split.
  /// `order` (optional, a permutation of 0..N-1) is the order rays are traced in: packet k of width
  /// W holds rays order[Wk..Wk+W-1], so callers put similar directions together (results still go
  /// to out[ray]).
  void intersect(const Eigen::Vector3f& origin, const Eigen::Matrix3Xf& dirs, float t_near_m, float t_far_m,
                 float* out, const rt::ThreadBudget* budget, TraceMode mode = TraceMode::Packet16,
                 const std::uint32_t* order = nullptr) const;

  /// Distance from p to the closest point of the mesh if it is within max_radius_m, else kNoHit.
  /// (Embree point query over the BVH with an exact point-triangle distance.)
  float closest_distance(const Eigen::Vector3f& p,
                         float max_radius_m = std::numeric_limits<float>::infinity()) const;

  const TriangleMesh& mesh() const { return mesh_; }

 private:
  struct Impl;
  TriangleMesh mesh_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace gmmx::sim
