#pragma once
// The built-in procedural cave: a seeded, closed (watertight) triangle mesh generated at start-up,
// modelled on the paper's evaluation world (Section VI-A: a 30 m x 40 m x 6 m cave).
//
// Construction (all randomness from Random123 Philox keyed by the seed, so a seed gives the same
// mesh on every machine and thread count):
//  1. A jittered 3 x 4 grid of tunnel nodes; a random spanning tree of the grid's neighbour graph
//     plus `extra_loops` extra edges gives junctions and loops; tree leaves and `spurs` short
//     branches give dead ends; one node becomes a chamber (an ellipsoid of `chamber_semi_axes_m`).
//  2. Tunnels are curved capsule chains whose half-width varies between the nodes' radii and a
//     random mid radius (tunnel widths `min_width_m`..`max_width_m`), flattened vertically to at most
//     `max_half_height_m`, plus 3-D value noise on the walls (uneven floor, ceiling and walls).
//  3. The free-space field is sampled on a grid of `resolution_m` and its zero level set extracted
//     with marching tetrahedra (Kuhn 6-tetrahedron split, edge-shared vertices): a closed
//     2-manifold, so every ray cast from inside hits the mesh.
//  4. Start poses: the most open nodes (clearance measured on the mesh with the ray caster's
//     point query), at least `min_start_clearance_m` from the walls and `min_start_separation_m`
//     from each other, facing along a tunnel.

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "pipeline/sim/mesh.h"
#include "pipeline/types.h"

namespace gmmx::sim {

struct CaveConfig {
  std::uint64_t seed = 1;
  Eigen::Vector3f size_m{30.0f, 40.0f, 6.0f};  ///< the paper's cave volume (Sec. VI-A), from the origin
  float resolution_m = 0.25f;      ///< field sampling step: 1/8 of the narrowest tunnel width
  float min_width_m = 2.0f;        ///< tunnel widths "about 2-8 m" (the paper's and SubT's caves)
  float max_width_m = 8.0f;
  float max_half_height_m = 2.3f;  ///< tunnels at most 4.6 m tall inside the 6 m volume
  float wall_margin_m = 0.3f;      ///< rock kept between the cave and the volume's faces
  Eigen::Vector3f chamber_semi_axes_m{5.5f, 4.5f, 2.6f};  ///< an 11 x 9 x 5.2 m chamber
  float noise_amplitude_m = 0.35f; ///< wall roughness, low octave (wavelength 2.5 m); high octave 1/3 of it
  int extra_loops = 2;             ///< edges added to the spanning tree (cycles through junctions)
  int spurs = 2;                   ///< short dead-end branches
  float min_start_clearance_m = 1.5f;
  float min_start_separation_m = 8.0f;
  int num_starts = 3;              ///< the paper uses 3 start positions
};

struct CaveLayout {
  std::vector<Eigen::Vector3f> nodes;          ///< tunnel nodes (centreline points)
  std::vector<std::pair<int, int>> edges;      ///< tunnels between nodes
  std::vector<int> junctions;                  ///< nodes with 3 or more tunnels
  std::vector<Eigen::Vector3f> dead_ends;      ///< centreline tips of tunnels that end
  Eigen::Vector3f chamber_center = Eigen::Vector3f::Zero();
  std::vector<Eigen::Vector3f> start_positions;
  std::vector<double> start_yaw_rad;
  std::vector<float> start_clearance_m;
};

struct ProceduralCave {
  TriangleMesh mesh;
  CaveLayout layout;
  Box bounds;  ///< the volume, [0, size_m]
};

/// Throws std::invalid_argument for a bad config, std::runtime_error if the seed yields fewer than
/// num_starts valid start poses (no seed in 1..1000 does with the defaults; see the tests).
ProceduralCave generate_cave(const CaveConfig& config = {});

}  // namespace gmmx::sim
