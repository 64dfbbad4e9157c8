#pragma once
// The novelty filter of the link: before a keyframe is encoded, its components that the map
// already sent explains are dropped. "Explained": a component of the same mixture kind (occupied or
// free) in a keyframe sent before, whose origin lies within overlap_radius_m, is within
// max_hellinger of it in Hellinger distance,
//   H^2 = 1 - det(S1)^(1/4) det(S2)^(1/4) / det(S)^(1/2) exp(-(m1 - m2)^T S^-1 (m1 - m2) / 8),
//   S = (S1 + S2) / 2,
// which is 0 for equal Gaussians and 1 for disjoint ones. The kept components' weights are
// renormalised and the mixture's support N scaled by their total weight, so each kept component
// keeps its number of points w_m N (the reconstruction's samples) and the dropped ones cost nothing.
// The base station's map then differs from the onboard one; the base station's is what counts.

#include <cstddef>
#include <string>
#include <vector>

#include "pipeline/keyframe.h"

namespace gmmx::link {

struct NoveltyConfig {
  /// Hellinger distance below which a component counts as sent already (0: the filter is off).
  double max_hellinger = 0.0;
  /// Keyframes sent before whose sensor origin lies within this distance are compared: 2 r_max,
  /// the farthest two keyframes' components can overlap.
  double overlap_radius_m = 10.0;
  /// Throws std::invalid_argument naming the field: max_hellinger in [0, 1], overlap_radius_m >= 0.
  void validate(const std::string& path = "NoveltyConfig") const;
};

/// Hellinger distance of two Gaussians (the formula above, in double).
double hellinger(const GaussianComponent& a, const GaussianComponent& b);

class NoveltyFilter {
 public:
  explicit NoveltyFilter(const NoveltyConfig& config = {});
  /// The keyframe as it is sent (see the file comment); remembers it for the next ones. A mixture
  /// whose components are all explained becomes empty, with support 0.
  Keyframe filter(const Keyframe& keyframe);

  std::size_t kept() const { return kept_; }
  std::size_t dropped() const { return dropped_; }

 private:
  NoveltyConfig config_;
  std::vector<Keyframe> sent_;
  std::size_t kept_ = 0, dropped_ = 0;
};

}  // namespace gmmx::link
