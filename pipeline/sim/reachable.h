#pragma once
// Ground truth of completion (harness side): the free space of a world mesh that a robot starting at
// a point could reach, at the evaluation's resolution, inside the exploration bounds; the volume the
// time-to-50/90/95/99% metrics divide by.
//
// Cells are lattice cells (key = floor(p / resolution_m), the lattice of the entropy grid and of
// OctoMap). A cell is blocked if a triangle overlaps it (sim::triangle_box_overlap on the cell
// enlarged by 1e-4 of the resolution, as MeshVoxels, so a surface on a cell face blocks both
// sides), and free otherwise; the reachable cells are the free cells 6-connected to the start's cell
// without leaving the bounds (snapped outwards to the lattice, as EntropyGrid's). Everything is
// sparse: triangles are voxelised into a CellSet (a bit per cell in 8^3 blocks, in parallel), and
// the flood fill works on whole blocks, eight 64-bit slices at a time, visiting only blocks it
// reaches; memory is a bit per cell of the surface and of the reachable space.
//
// Cache: reachable_cached() stores each result in a file named by a hash of (mesh content hash,
// start, bounds, resolution) under the cache directory, and reads it back next time. A file that is
// unreadable, corrupt (checksum) or for other inputs is ignored with a warning on stderr and the
// result recomputed; writes go to a temporary file renamed into place, and a failed write is a
// warning (the result is still returned).

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "pipeline/map/block_grid.h"
#include "pipeline/sim/mesh.h"
#include "pipeline/types.h"

namespace gmmx::rt {
class Runtime;
}

namespace gmmx::sim {

struct ReachableQuery {
  Eigen::Vector3f start_m = Eigen::Vector3f::Zero();  ///< world point the fill starts from
  Box bounds;                                         ///< the fill never leaves these (snapped outwards)
  float resolution_m = 0.2f;                          ///< the evaluation's (Sec. VI)
};

struct Reachable {
  CellSet cells;               ///< lattice keys of the reachable free cells
  std::size_t cell_count = 0;  ///< cells.count()
  double volume_m3 = 0.0;      ///< cell_count x resolution^3
};

/// The mesh's triangles voxelised: every lattice cell inside the bounds' lattice box that a triangle
/// overlaps. Parallel over triangles inside runtime.threads().
CellSet blocked_cells(rt::Runtime& runtime, const TriangleMesh& mesh, const Box& bounds, float resolution_m);

/// Flood fill from the start (no cache). Throws std::invalid_argument for empty or non-finite
/// bounds, a bad resolution, a start outside the bounds or in a blocked cell; std::length_error if
/// the sets exceed memory_limit_bytes.
Reachable compute_reachable(rt::Runtime& runtime, const TriangleMesh& mesh, const ReachableQuery& query,
                            std::size_t memory_limit_bytes = kDefaultMapMemoryLimitBytes);

/// $GMMX_CACHE_DIR if set and non-empty, else $XDG_CACHE_HOME/gmmx, else $HOME/.cache/gmmx (empty
/// path when none of them is set).
std::filesystem::path default_cache_dir();
/// The cache file of a query under dir: reachable-<16 hex digits of the key's hash>.bin.
std::filesystem::path reachable_cache_path(const std::filesystem::path& dir, std::uint64_t mesh_hash,
                                           const ReachableQuery& query);
/// Writes the result (checked, atomically via rename). Returns false with *error set on failure.
bool save_reachable(const std::filesystem::path& file, std::uint64_t mesh_hash, const ReachableQuery& query,
                    const Reachable& reachable, std::string* error = nullptr);
/// Reads a result written by save_reachable for exactly these inputs; nullopt with *why set when the
/// file is missing, unreadable, corrupt or for other inputs.
std::optional<Reachable> load_reachable(const std::filesystem::path& file, std::uint64_t mesh_hash,
                                        const ReachableQuery& query, std::string* why = nullptr);

/// compute_reachable through the cache in cache_dir (empty: no cache). *from_cache says whether the
/// result was read from the cache.
Reachable reachable_cached(rt::Runtime& runtime, const TriangleMesh& mesh, const ReachableQuery& query,
                           const std::filesystem::path& cache_dir = default_cache_dir(), bool* from_cache = nullptr);

}  // namespace gmmx::sim
