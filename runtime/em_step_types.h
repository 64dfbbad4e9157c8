#pragma once
// Contract types of the windowed EM kernel (runtime/em_step.h states the layout), shared with its
// CPU body.
#include <cstdint>

namespace gmmx::rt {

/// One window of an EM batch: its points, its components and the centre subtracted from its points.
struct EmWindow {
  std::uint32_t point_offset = 0;
  std::uint32_t point_count = 0;
  std::uint32_t component_offset = 0;
  std::uint32_t component_count = 0;
  float centre[3] = {0.0f, 0.0f, 0.0f};  ///< m, subtracted from the window's points
};

}  // namespace gmmx::rt
