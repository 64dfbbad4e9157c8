#pragma once
// Brute-force ray casting and closest-point queries against a triangle list, in double precision:
// the reference the Embree-based simulator (pipeline/sim/ray_caster.h) is tested against.

#include <limits>

#include <Eigen/Core>

#include "pipeline/sim/mesh.h"

namespace gmmx::reference {

/// Moller-Trumbore ("Fast, Minimum Storage Ray/Triangle Intersection", 1997): the distance t > 0
/// along unit `dir` at which the ray meets triangle (a, b, c), or +infinity. Two-sided.
double ray_triangle(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, const Eigen::Vector3d& a,
                    const Eigen::Vector3d& b, const Eigen::Vector3d& c);

/// Smallest ray_triangle over every triangle of the mesh (+infinity if none).
double ray_mesh(const sim::TriangleMesh& mesh, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir);

/// Distance from p to the closest point of any triangle: exhaustive, with the closest point on each
/// triangle found by minimising over the face interior (barycentric projection) and the three edges.
double point_mesh_distance(const sim::TriangleMesh& mesh, const Eigen::Vector3d& p);

}  // namespace gmmx::reference
