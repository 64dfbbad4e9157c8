#pragma once
// A Source yields sensor frames in time order: simulated scans (pipeline/sim/sim_source.h) or files
// replayed from disk (pipeline/sim/file_source.h). Each Frame (pipeline/types.h) carries its time,
// the sensor pose T_W_S (ground truth in simulation, the pose file on replay), the returns in the
// sensor frame in scan order and the unit directions of beams that returned nothing.

#include <cstddef>
#include <optional>
#include <string>

#include "pipeline/types.h"

namespace gmmx::sim {

class Source {
 public:
  virtual ~Source() = default;
  /// The next frame, or nullopt when the source is exhausted. Throws io::FormatError for a
  /// malformed file (file sources) naming the file and the problem.
  virtual std::optional<Frame> next() = 0;
  /// Frames this source will yield in total, if known in advance.
  virtual std::optional<std::size_t> size() const { return std::nullopt; }
  /// One line for logs: what the frames come from.
  virtual std::string describe() const = 0;
};

}  // namespace gmmx::sim
