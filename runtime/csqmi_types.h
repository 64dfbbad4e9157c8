#pragma once
// Contract types of the CSQMI kernel (runtime/csqmi.h), shared with its CPU body.
#include <cstdint>
#include <span>

#include "runtime/grid_types.h"

namespace gmmx::rt {

/// The occupancy grid the beams traverse (spec.cell_count() values per array, GridSpec's layout):
/// p = 1 / (1 + exp(-log_odds)) where observed != 0, else the prior 0.5.
struct CsqmiGrid {
  GridSpec spec;
  std::span<const float> log_odds;
  std::span<const std::uint8_t> observed;
};

}  // namespace gmmx::rt
