#pragma once
// The OpenCL C sources and shared headers of kernels/, embedded into the binary at build time by
// cmake/GmmxEmbedKernels.cmake (the generated kernel_sources.cpp defines embedded_kernel_sources()).

#include <string>
#include <string_view>
#include <vector>

namespace gmmx::rt {

struct EmbeddedSource {
  std::string_view name;  ///< "kernels/<file>", as #include "kernels/<file>" names it
  std::string_view text;
};

const std::vector<EmbeddedSource>& embedded_kernel_sources();

/// The text of kernels/<name> with every #include "kernels/..." resolved from the embedded set
/// (each header once), so a program builds without the source tree. Throws std::runtime_error on an
/// unknown file.
std::string expand_kernel_source(std::string_view name);

}  // namespace gmmx::rt
