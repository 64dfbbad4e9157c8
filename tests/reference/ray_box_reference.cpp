#include "reference/ray_box_reference.h"

namespace gmmx::reference {

bool segment_meets_box(const Eigen::Vector3d& o, const Eigen::Vector3d& e, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  const Eigen::Vector3d d = e - o;
  double t0 = 0.0, t1 = 1.0;
  // Half-space n . p <= c for the 6 faces: -p_a <= -lo_a and p_a <= hi_a.
  for (int a = 0; a < 3; ++a) {
    const double p[2] = {-d(a), d(a)};
    const double q[2] = {o(a) - lo(a), hi(a) - o(a)};
    for (int s = 0; s < 2; ++s) {
      if (p[s] == 0.0) {
        if (q[s] < 0.0) return false;  // parallel and outside this face
        continue;
      }
      const double r = q[s] / p[s];
      if (p[s] < 0.0) t0 = std::max(t0, r);  // entering
      else t1 = std::min(t1, r);             // leaving
      if (t0 > t1) return false;
    }
  }
  return true;
}

}  // namespace gmmx::reference
