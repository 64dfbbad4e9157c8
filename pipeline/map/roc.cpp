#include "pipeline/map/roc.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/map/scan_rays.h"
#include "runtime/runtime.h"

namespace gmmx {

LocalGrid reference_grid(rt::Runtime& runtime, std::span<const Frame> frames, const ReferenceGridConfig& config) {
  LocalGridConfig m;
  m.resolution_m = config.resolution_m;
  LocalGrid grid = LocalGrid::covering(config.box, m, config.sensor);
  for (const Frame& f : frames) {
    const ScanRays rays = scan_rays(f, config.sensor.r_max());
    grid.insert(runtime, rays.batch(), {}, config.sensor.r_max());  // inverse sensor model, one batch per scan
  }
  return grid;
}

double roc_auc(std::span<const float> scores, std::span<const std::uint8_t> labels) {
  if (scores.size() != labels.size()) {
    throw std::invalid_argument("roc_auc: " + std::to_string(scores.size()) + " scores for " + std::to_string(labels.size()) +
                                " labels");
  }
  for (float s : scores) {
    if (std::isnan(s)) throw std::invalid_argument("roc_auc: NaN score");
  }
  const std::size_t n = scores.size();
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return scores[a] < scores[b]; });
  // Mann-Whitney U: sum of the (1-based, tie-averaged) ranks of the positives.
  double rank_sum = 0.0;
  std::size_t positives = 0;
  for (std::size_t i = 0; i < n;) {
    std::size_t j = i;
    while (j < n && scores[order[j]] == scores[order[i]]) ++j;
    const double avg_rank = 0.5 * static_cast<double>(i + 1 + j);  // mean of ranks i+1 .. j
    for (std::size_t k = i; k < j; ++k) {
      if (labels[order[k]]) {
        rank_sum += avg_rank;
        ++positives;
      }
    }
    i = j;
  }
  const std::size_t negatives = n - positives;
  if (positives == 0 || negatives == 0) {
    throw std::invalid_argument("roc_auc: needs both classes (" + std::to_string(positives) + " positives, " +
                                std::to_string(negatives) + " negatives)");
  }
  const double p = static_cast<double>(positives), q = static_cast<double>(negatives);
  const double u = rank_sum - p * (p + 1.0) / 2.0;
  return u / (p * q);
}

OccupancyAuc occupancy_auc(const GridView& reference, std::span<const float> predicted_probability) {
  const std::size_t cells = reference.spec.cell_count();
  if (predicted_probability.size() != cells) {
    throw std::invalid_argument("occupancy_auc: " + std::to_string(predicted_probability.size()) +
                                " predicted probabilities for " + std::to_string(cells) + " reference cells");
  }
  OccupancyAuc r;
  std::vector<float> scores;
  std::vector<std::uint8_t> labels;
  scores.reserve(cells);
  labels.reserve(cells);
  for (std::size_t i = 0; i < cells; ++i) {
    const CellClass c = reference.classify(i);
    if (c == CellClass::Unknown) {
      ++r.unknown;
      continue;
    }
    const bool occ = c == CellClass::Occupied;
    (occ ? r.positives : r.negatives) += 1;
    scores.push_back(predicted_probability[i]);
    labels.push_back(occ ? 1 : 0);
  }
  r.auc = roc_auc(scores, labels);
  return r;
}

OccupancyAuc occupancy_auc(const GridView& reference, const GridView& predicted) {
  const GridSpec& a = reference.spec;
  const GridSpec& b = predicted.spec;
  const float tol = 1e-4f * a.resolution_m;  // float rounding of lattice origins
  if (a.dims != b.dims || a.resolution_m != b.resolution_m || ((a.origin_m - b.origin_m).cwiseAbs().array() > tol).any()) {
    throw std::invalid_argument("occupancy_auc: reference and predicted grids differ in origin, dims or resolution");
  }
  std::vector<float> p(a.cell_count());
  for (std::size_t i = 0; i < p.size(); ++i) p[i] = predicted.probability(i);
  return occupancy_auc(reference, p);
}

}  // namespace gmmx
