#pragma once
// Small exact geometric primitives the simulator needs outside Embree.

#include <Eigen/Core>

namespace gmmx::sim {

/// Closest point to p on triangle (a, b, c) (Ericson, "Real-Time Collision Detection", 5.1.5:
/// Voronoi regions of the vertices, then the edges, then the face). Works for degenerate triangles.
template <class Scalar>
Eigen::Matrix<Scalar, 3, 1> closest_point_on_triangle(const Eigen::Matrix<Scalar, 3, 1>& p,
                                                       const Eigen::Matrix<Scalar, 3, 1>& a,
                                                       const Eigen::Matrix<Scalar, 3, 1>& b,
                                                       const Eigen::Matrix<Scalar, 3, 1>& c) {
  using V = Eigen::Matrix<Scalar, 3, 1>;
  const V ab = b - a, ac = c - a, ap = p - a;
  const Scalar d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const V bp = p - b;
  const Scalar d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const Scalar vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const Scalar den = d1 - d3;
    return den > 0 ? V(a + (d1 / den) * ab) : a;
  }
  const V cp = p - c;
  const Scalar d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const Scalar vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const Scalar den = d2 - d6;
    return den > 0 ? V(a + (d2 / den) * ac) : a;
  }
  const Scalar va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const Scalar den = (d4 - d3) + (d5 - d6);
    return den > 0 ? V(b + ((d4 - d3) / den) * (c - b)) : b;
  }
  const Scalar sum = va + vb + vc;
  if (!(sum > 0)) {  // degenerate (zero-area) triangle: nearest of the three edges
    auto seg = [&p](const V& s0, const V& s1) {
      const V d = s1 - s0;
      const Scalar l2 = d.squaredNorm();
      Scalar t = l2 > 0 ? (p - s0).dot(d) / l2 : Scalar(0);
      t = t < 0 ? Scalar(0) : (t > 1 ? Scalar(1) : t);
      return V(s0 + t * d);
    };
    V best = seg(a, b);
    for (const V& q : {seg(b, c), seg(c, a)})
      if ((q - p).squaredNorm() < (best - p).squaredNorm()) best = q;
    return best;
  }
  const Scalar v = vb / sum, w = vc / sum;
  return a + ab * v + ac * w;
}

}  // namespace gmmx::sim
