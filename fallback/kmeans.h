#pragma once
// CPU k-means of one window's points (the initialisation of windowed EM, runtime/kmeans.h): k-means++
// seeding (Arthur & Vassilvitskii 2007), Lloyd iterations and the moments of the hard assignment,
// over SoA float copies (the distance loops vectorise over points). Serial and deterministic.
#include <cstddef>
#include <span>

#include "runtime/kmeans_types.h"

namespace gmmx::fallback {

/// n points as xyz triples (3 x n column-major floats), components in [1, n], uniforms.size() >=
/// components (uniforms in [0, 1): the first picks the first centre uniformly, the j-th the j-th
/// centre with probability proportional to D^2), then up to lloyd_iterations Lloyd iterations
/// (ties to the lower index, stopping when no label changes).
rt::KMeansMoments kmeans(const float* xyz, std::size_t n, std::size_t components, std::span<const double> uniforms,
                         int lloyd_iterations, double nk_epsilon);

}  // namespace gmmx::fallback
