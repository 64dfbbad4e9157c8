#include "reference/ray_mesh.h"

#include <algorithm>
#include <cmath>

namespace gmmx::reference {

double ray_triangle(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& a,
                    const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const double inf = std::numeric_limits<double>::infinity();
  const Eigen::Vector3d e1 = b - a, e2 = c - a;
  const Eigen::Vector3d p = d.cross(e2);
  const double det = e1.dot(p);
  if (std::abs(det) < 1e-15) return inf;  // parallel to the plane (or degenerate)
  const double inv = 1.0 / det;
  const Eigen::Vector3d s = o - a;
  const double u = s.dot(p) * inv;
  if (u < 0.0 || u > 1.0) return inf;
  const Eigen::Vector3d q = s.cross(e1);
  const double v = d.dot(q) * inv;
  if (v < 0.0 || u + v > 1.0) return inf;
  const double t = e2.dot(q) * inv;
  return t > 0.0 ? t : inf;
}

double ray_mesh(const sim::TriangleMesh& m, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  double best = std::numeric_limits<double>::infinity();
  for (Eigen::Index t = 0; t < m.triangles.cols(); ++t)
    best = std::min(best, ray_triangle(o, d, m.vertices.col(m.triangles(0, t)).cast<double>(),
                                       m.vertices.col(m.triangles(1, t)).cast<double>(),
                                       m.vertices.col(m.triangles(2, t)).cast<double>()));
  return best;
}

namespace {
double point_segment(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d d = b - a;
  const double l2 = d.squaredNorm();
  const double t = l2 > 0.0 ? std::clamp((p - a).dot(d) / l2, 0.0, 1.0) : 0.0;
  return (a + t * d - p).norm();
}
}  // namespace

double point_mesh_distance(const sim::TriangleMesh& m, const Eigen::Vector3d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (Eigen::Index t = 0; t < m.triangles.cols(); ++t) {
    const Eigen::Vector3d a = m.vertices.col(m.triangles(0, t)).cast<double>();
    const Eigen::Vector3d b = m.vertices.col(m.triangles(1, t)).cast<double>();
    const Eigen::Vector3d c = m.vertices.col(m.triangles(2, t)).cast<double>();
    // Edges always; the face if p projects inside it (barycentric coordinates all >= 0).
    double d = std::min({point_segment(p, a, b), point_segment(p, b, c), point_segment(p, c, a)});
    const Eigen::Vector3d n = (b - a).cross(c - a);
    const double n2 = n.squaredNorm();
    if (n2 > 0.0) {
      const Eigen::Vector3d q = p - n * ((p - a).dot(n) / n2);
      const double wa = (c - b).cross(q - b).dot(n), wb = (a - c).cross(q - c).dot(n), wc = (b - a).cross(q - a).dot(n);
      if (wa >= 0.0 && wb >= 0.0 && wc >= 0.0) d = std::min(d, (q - p).norm());
    }
    best = std::min(best, d);
  }
  return best;
}

}  // namespace gmmx::reference
