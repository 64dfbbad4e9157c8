#include "pipeline/version.h"

namespace gmmx {
std::string_view version() { return GMMX_VERSION_STRING; }
}  // namespace gmmx
