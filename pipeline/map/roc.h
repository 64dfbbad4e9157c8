#pragma once
// Reconstruction accuracy (Section VI, Fig. 6): the reference occupancy grid made by ray tracing the
// raw scans with the inverse sensor model over a box, and the ROC AUC of a predicted occupancy
// probability grid against it.

#include <cstddef>
#include <cstdint>
#include <span>

#include "pipeline/map/grid_view.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/sensor_model.h"
#include "pipeline/types.h"

namespace gmmx {

namespace rt {
class Runtime;
}

struct ReferenceGridConfig {
  Box box;                    ///< region evaluated, world metres (snapped outwards to the lattice)
  float resolution_m = 0.2f;  ///< Fig. 6 evaluates 0.1, 0.2 and 0.4 m
  SensorModel sensor;         ///< split of the raw scans at r_max (Sec. VI) and the inverse sensor model
};

/// The reference grid: every frame's raw rays (scan_rays at r_max) traced into a grid covering the
/// box, one batch per frame, in order.
LocalGrid reference_grid(rt::Runtime& runtime, std::span<const Frame> frames, const ReferenceGridConfig& config);

/// ROC AUC of scores against binary labels by the Mann-Whitney U statistic: the probability that a
/// random positive scores above a random negative, ties counting 1/2 (equal to
/// sklearn.metrics.roc_auc_score). Throws std::invalid_argument on size mismatch, NaN scores, or
/// when there are no positives or no negatives.
double roc_auc(std::span<const float> scores, std::span<const std::uint8_t> labels);

struct OccupancyAuc {
  double auc = 0.0;
  std::size_t positives = 0;  ///< reference cells occupied
  std::size_t negatives = 0;  ///< reference cells free
  std::size_t unknown = 0;    ///< reference cells unknown (not scored)
};

/// AUC of predicted's probabilities (unknown predicted cells score 0.5) on the cells known in
/// reference, labelled by reference.classify (occupied = positive). The two grids must have the same
/// spec (same origin, dims and resolution); throws std::invalid_argument otherwise.
OccupancyAuc occupancy_auc(const GridView& reference, const GridView& predicted);
/// The same with predicted probabilities as a plain array in the reference's layout.
OccupancyAuc occupancy_auc(const GridView& reference, std::span<const float> predicted_probability);

}  // namespace gmmx
