#include "runtime/kmeans.h"

#include <stdexcept>
#include <string>

#include "fallback/kmeans.h"

namespace gmmx::rt {

KMeansMoments kmeans(const float* xyz, std::size_t n, std::size_t components, std::span<const double> uniforms,
                     int lloyd_iterations, double nk_epsilon) {
  if (components < 1 || components > n)
    throw std::invalid_argument("kmeans: " + std::to_string(components) + " components for " + std::to_string(n) +
                                " points");
  if (uniforms.size() < components)
    throw std::invalid_argument("kmeans: " + std::to_string(uniforms.size()) + " uniforms for " +
                                std::to_string(components) + " components");
  return fallback::kmeans(xyz, n, components, uniforms, lloyd_iterations, nk_epsilon);
}

}  // namespace gmmx::rt
