#pragma once
// Reference for the ray-box kernel: Liang-Barsky clipping of the segment against the six half-spaces
// of the closed box, in double.
#include <Eigen/Core>

namespace gmmx::reference {

/// True iff the segment o -> e (t in [0, 1]) meets the closed box [lo, hi].
bool segment_meets_box(const Eigen::Vector3d& o, const Eigen::Vector3d& e, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);

}  // namespace gmmx::reference
