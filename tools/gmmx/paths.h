#pragma once
// Where the gmmx command line finds its plotting and report scripts, relative to its own binary,
// so the same lookup works in the build tree and in an installed prefix.
#include <string>

namespace gmmx::cli {

/// The scripts directory: $GMMX_SCRIPTS_DIR if set, else <dir of the gmmx binary>/../share/gmmx/scripts
/// (installed layout), else <dir of the binary>/share/gmmx/scripts (the build tree's link to
/// tools/scripts). Empty when none exists.
std::string scripts_dir();

}  // namespace gmmx::cli
