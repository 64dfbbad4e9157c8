#pragma once
// Ground truth for reconstruction accuracy (Section VI, Fig. 6): the world mesh voxelised on the
// lattice of a GridSpec. A cell is Occupied if any triangle overlaps it (exact triangle/box overlap,
// Akenine-Moller's separating-axis test, on the cell enlarged by 1e-4 of the resolution so a surface
// exactly on a cell face cannot slip between two cells), Free if it is reachable from the seed points through
// non-occupied cells (6-connected flood fill: the cave's interior), and Unknown otherwise (rock, or
// space not connected to the seeds). view() exposes it as a GridView (Occupied/Free log-odds +-10),
// the type pipeline/map/roc.h's occupancy_auc scores a reconstruction against.

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/grid_view.h"
#include "pipeline/sim/mesh.h"
#include "pipeline/types.h"

namespace gmmx::sim {

/// Exact overlap of triangle (a, b, c) with the axis-aligned box center +- half (SAT over the box
/// normals, the triangle normal and the 9 edge cross products; touching counts as overlap).
bool triangle_box_overlap(const Eigen::Vector3f& center, const Eigen::Vector3f& half, const Eigen::Vector3f& a,
                          const Eigen::Vector3f& b, const Eigen::Vector3f& c);

class MeshVoxels {
 public:
  /// Lattice covering `box` at `resolution_m` (dims = ceil(size / resolution)); throws
  /// std::invalid_argument for an empty box, a non-positive resolution or more than 2^31 cells.
  MeshVoxels(const TriangleMesh& mesh, const Box& box, float resolution_m);

  /// Flood-fills Free from every seed (world points; seeds in Occupied or outside cells are
  /// skipped). Returns the number of Free cells. Can be called again with more seeds.
  std::size_t fill_free(const std::vector<Eigen::Vector3f>& seeds);

  const GridSpec& spec() const { return spec_; }
  CellClass at(std::size_t i) const { return static_cast<CellClass>(cls_[i]); }
  CellClass at(const Eigen::Vector3f& p) const;
  std::size_t count(CellClass c) const;
  /// True if any Free cell lies on the lattice's outer faces (the fill leaked out of the mesh).
  bool free_touches_border() const;

  /// A GridView over this ground truth (valid while *this lives).
  GridView view() const;

 private:
  GridSpec spec_;
  std::vector<std::uint8_t> cls_;
  std::vector<float> log_odds_;
  std::vector<std::uint8_t> observed_;
  void sync_view_arrays();
};

}  // namespace gmmx::sim
