#pragma once
#include <string_view>

namespace gmmx {
/// The library version, "MAJOR.MINOR.PATCH".
std::string_view version();
}  // namespace gmmx
