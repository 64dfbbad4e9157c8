#pragma once
// A raw scan as a ray batch for runtime/raytrace.h: the scan split of Section IV-A applied to rays.
// A return with range < r_max is an occupied sample (its cell is hit); a return at range >= r_max
// and a beam with no return become free samples ending at r_max along the beam (Fig. 3: free space
// is projected to the mapping range). Non-finite points and zero-range returns are dropped (and
// counted), never traced.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "pipeline/types.h"
#include "runtime/raytrace.h"

namespace gmmx {

/// Owned storage of one or more scans as rays; batch() views it.
struct ScanRays {
  std::vector<float> origins_m;          ///< 3 per scan (the sensor origin, world)
  std::vector<float> endpoints_m;        ///< 3 per ray, world
  std::vector<std::uint8_t> occupied;    ///< 1 per ray
  std::vector<std::uint32_t> group_begin{0};  ///< scans' ray offsets (size = scans + 1)
  std::size_t dropped = 0;               ///< non-finite or zero-range points skipped

  /// Appends a frame: points and no-return directions, transformed by frame.T_W_S. r_max_m must be > 0.
  void append(const Frame& frame, float r_max_m);
  /// The same with the split already decided (mapping::SplitScan::classes: one per return, then one
  /// per no-return direction; 0 dropped, 1 occupied, 2 free), so the rays follow the GMMs' split.
  void append(const Frame& frame, float r_max_m, std::span<const std::uint8_t> classes);
  std::size_t ray_count() const { return occupied.size(); }
  rt::RayBatch batch() const;
  void clear();
};

/// ScanRays of one frame.
ScanRays scan_rays(const Frame& frame, float r_max_m);

/// Axis-aligned world bounds of the origins and end points of a batch (empty box for no rays).
Box ray_bounds(const rt::RayBatch& batch);

}  // namespace gmmx
