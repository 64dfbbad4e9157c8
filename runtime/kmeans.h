#pragma once
// k-means initialisation of one EM window (Section IV-A; pipeline/mapping/em_fit.cpp): k-means++
// seeding, Lloyd iterations and the moments of the hard assignment, on the CPU.
#include <cstddef>
#include <span>

#include "runtime/kmeans_types.h"

namespace gmmx::rt {

/// fallback/kmeans.h states the contract: n xyz triples, components in [1, n], one uniform in
/// [0, 1) per component for the k-means++ draws, up to lloyd_iterations Lloyd iterations. Throws
/// std::invalid_argument on components outside [1, n] or too few uniforms.
KMeansMoments kmeans(const float* xyz, std::size_t n, std::size_t components, std::span<const double> uniforms,
                     int lloyd_iterations, double nk_epsilon);

}  // namespace gmmx::rt
