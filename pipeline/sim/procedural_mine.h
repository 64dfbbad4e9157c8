#pragma once
// The built-in procedural mine: a seeded, closed (watertight, consistently oriented, normals facing
// the free space) triangle mesh of a multi-level tunnel network about 1 km x 1 km, for testing that
// mapping and planning scale with the map rather than with the world.
//
// Structure (all randomness from Random123 Philox keyed by the seed, so a seed gives the same mesh on
// every machine and thread count):
//  1. Levels: `levels` flat floors `level_spacing_m` apart. Every level has a node at each point of
//     one shared lattice spanning `extent_m` (about `node_spacing_m` apart; interior nodes jittered
//     by up to `node_jitter` of the spacing, border nodes only along the border, so the network
//     spans the extent exactly).
//  2. Ramps: `ramps_per_gap` lattice edges per pair of adjacent levels become ramps: a sloped
//     tunnel from a node on the lower level to its lattice neighbour on the upper one, flat near
//     both ends and rising at most `max_ramp_grade` in between (on the lattice: steps of one cell).
//     A ramp's lattice edge is used by no level, so nothing else runs above or below it.
//  3. Drifts per level: a main drift along one random lattice row (`main_width_m`), then a random
//     spanning tree of the remaining lattice edges (Kruskal) and `extra_loops_per_level` more
//     edges (loops). Leaves of the tree are dead ends; `stubs_per_level` short dead-end drifts
//     (`min_stub_m`..`max_stub_m`) leave nodes along unused lattice directions. Every tunnel is a
//     dogleg of axis-aligned legs (a jog halfway between its nodes), `min_width_m`..`max_width_m`
//     wide and `min_height_m`..`max_height_m` high; its walls and ceiling step by one cell at random
//     every `min_segment_m`..`max_segment_m` (roughness), staying within those ranges. Nodes where
//     three or more tunnels meet get a junction room `junction_room_extra_m` wider than their widest
//     tunnel.
//  4. Meshing: the free space is the union of axis-aligned boxes on a lattice of `cell_m` cubes;
//     cells touching only along an edge or at a corner are joined by filling a cell, so the
//     boundary is a 2-manifold; the boundary faces between free and rock cells are merged into
//     maximal rectangles per plane, each split at every mesh vertex on its sides (no T-junctions)
//     and triangulated (2 triangles, or a fan around its centre). Every edge is shared by exactly
//     two triangles of opposite orientation, and faces meet only along shared edges.
//  5. Start poses: the junction rooms nearest a list of targets (the centre of level 0, of level 1,
//     the south-west quarter of level 0, ...), with at least `min_start_clearance_m` measured on the
//     mesh and `min_start_separation_m` apart, facing along one of their tunnels.

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/sim/mesh.h"
#include "pipeline/types.h"

namespace gmmx::sim {

struct MineConfig {
  std::uint64_t seed = 1;
  Eigen::Vector2f extent_m{1000.0f, 1000.0f};  ///< span of the network's node lattice in x, y (the issue's 1 km x 1 km)
  int levels = 2;                      ///< at least two, joined by ramps
  float level_spacing_m = 15.0f;       ///< floor to floor: 10 m of rock between 5 m drifts
  float node_spacing_m = 125.0f;       ///< lattice pitch: 9 x 9 nodes per level over 1 km
  float node_jitter = 0.1f;            ///< fraction of the pitch: tunnels of neighbouring nodes stay pitch (1/2 - 3 jitter) = 25 m apart
  float min_width_m = 3.0f;            ///< tunnel widths 3-6 m (issue 11)
  float max_width_m = 6.0f;
  float main_width_m = 5.0f;           ///< the main drift of each level is this wide at least (and <= max_width_m)
  float min_height_m = 4.0f;           ///< typical mine drifts; leaves > 1.5 m above and below a 0.5 m vehicle at mid height
  float max_height_m = 5.0f;
  float cell_m = 0.5f;                 ///< lattice cube: widths and heights are multiples of it
  float min_segment_m = 2.0f;          ///< wall/ceiling roughness: a one-cell step every 2-6 m
  float max_segment_m = 6.0f;
  int extra_loops_per_level = 6;       ///< lattice edges added to each level's spanning tree (loops)
  int stubs_per_level = 12;            ///< short dead-end drifts per level
  float min_stub_m = 15.0f;
  float max_stub_m = 40.0f;            ///< < pitch x (1 - 2 jitter) / 2: stubs never reach another tunnel
  int ramps_per_gap = 2;               ///< ramps between each pair of adjacent levels
  float max_ramp_grade = 0.2f;         ///< rise over run (11.3 deg): mine declines are 1:7-1:5
  float ramp_flat_m = 10.0f;           ///< level stretch at each end of a ramp, before and after the slope
  float junction_room_extra_m = 2.0f;  ///< junction rooms: widest tunnel + this, so starts there have > 1.5 m clearance
  float rock_margin_m = 5.0f;          ///< rock between the outermost walls and the sides of the world box
  float floor_margin_m = 2.0f;         ///< rock below the lowest floor and above the highest ceiling
  int num_starts = 3;                  ///< the paper uses 3 start positions
  float min_start_clearance_m = 1.5f;
  float min_start_separation_m = 50.0f;

  /// Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

/// The generator's own tunnel graph (world frame, metres).
struct MineLayout {
  enum class Kind { Drift, MainDrift, Stub, Ramp };
  struct Tunnel {
    int a = 0, b = 0;                  ///< node indices (a ramp: a on the lower level)
    Kind kind = Kind::Drift;
    /// Floor centreline from node a to node b: corners of the dogleg and, for ramps, where the
    /// slope starts and ends (linear in between; the mesh's floor is within half a cell of it).
    std::vector<Eigen::Vector3f> path;
    float width_m = 0.0f;              ///< nominal width; segments differ by up to 2 cells within the range
    float height_m = 0.0f;             ///< nominal height; segments differ by up to 1 cell within the range
  };
  std::vector<Eigen::Vector3f> nodes;  ///< floor centre of every node (lattice nodes, then stub tips)
  std::vector<int> node_level;
  std::vector<Tunnel> tunnels;
  std::vector<int> junctions;          ///< nodes with 3 or more tunnels (each has a junction room)
  std::vector<int> dead_ends;          ///< nodes with one tunnel
  std::vector<float> room_half_size_m; ///< per node: half the side of its junction room (0: none)
  std::vector<Eigen::Vector3f> start_positions;
  std::vector<double> start_yaw_rad;
  std::vector<float> start_clearance_m;
  std::vector<std::string> start_names;  ///< "level0-center", "level1-center", "level0-south-west", ...

  /// Number of tunnels at node n.
  int degree(int n) const;
};

struct ProceduralMine {
  TriangleMesh mesh;
  MineLayout layout;
  Box bounds;                          ///< the mine's box, from the origin: the exploration bounds
  std::size_t free_cells = 0;          ///< cells of the free space (cell_m^3 each)
  std::size_t joined_cells = 0;        ///< cells filled to remove edge/corner contacts
};

/// Throws std::invalid_argument for a bad config, std::runtime_error if the seed yields fewer than
/// num_starts start poses (no seed in 1..20 does with the defaults; see the tests).
ProceduralMine generate_mine(const MineConfig& config = {});

/// An axis-aligned box of lattice cells [min, max) (half-open, cell indices).
struct CellBox {
  Eigen::Vector3i min = Eigen::Vector3i::Zero();
  Eigen::Vector3i max = Eigen::Vector3i::Zero();
};

struct CellUnionMesh {
  TriangleMesh mesh;
  std::size_t free_cells = 0;          ///< cells in the union, after joining
  std::size_t joined_cells = 0;        ///< cells filled to remove edge/corner contacts
};

/// The closed boundary of the union of `boxes` on a lattice of `dims` cubes of side `cell_m` whose
/// cell (0, 0, 0) starts at `origin` (step 4 above): triangles counter-clockwise seen from the free
/// side. Throws std::invalid_argument if a box is empty or not inside `dims`.
CellUnionMesh mesh_cell_union(const std::vector<CellBox>& boxes, const Eigen::Vector3i& dims, float cell_m,
                              const Eigen::Vector3f& origin);

}  // namespace gmmx::sim
