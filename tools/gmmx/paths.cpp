#include "tools/gmmx/paths.h"

#include <cstdlib>
#include <filesystem>
#include <system_error>

namespace gmmx::cli {

std::string scripts_dir() {
  namespace fs = std::filesystem;
  if (const char* d = std::getenv("GMMX_SCRIPTS_DIR"); d && *d) return d;
  std::error_code ec;
  const fs::path exe = fs::canonical("/proc/self/exe", ec);
  if (ec) return {};
  for (const fs::path& dir : {exe.parent_path().parent_path() / "share/gmmx/scripts", exe.parent_path() / "share/gmmx/scripts"})
    if (fs::is_directory(dir, ec)) return dir.string();
  return {};
}

}  // namespace gmmx::cli
