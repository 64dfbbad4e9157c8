#include "runtime/kernel_sources.h"

#include <set>
#include <stdexcept>

namespace gmmx::rt {

namespace {

std::string_view find_source(std::string_view name) {
  for (const auto& s : embedded_kernel_sources())
    if (s.name == name) return s.text;
  throw std::runtime_error("no embedded kernel source named '" + std::string(name) + "'");
}

void expand(std::string_view name, std::set<std::string, std::less<>>& seen, std::string& out) {
  if (seen.count(name)) return;  // every shared header is include-guarded; inline it once
  seen.emplace(name);
  const std::string_view text = find_source(name);
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t eol = text.find('\n', pos);
    if (eol == std::string_view::npos) eol = text.size();
    const std::string_view line = text.substr(pos, eol - pos);
    const std::size_t first = line.find_first_not_of(" \t");
    constexpr std::string_view kInclude = "#include \"kernels/";
    if (first != std::string_view::npos && line.substr(first, kInclude.size()) == kInclude) {
      const std::size_t open = line.find('"', first);
      const std::size_t close = line.find('"', open + 1);
      if (close == std::string_view::npos) throw std::runtime_error("malformed #include in " + std::string(name));
      expand(line.substr(open + 1, close - open - 1), seen, out);
    } else {
      out.append(line);
      out.push_back('\n');
    }
    pos = eol + 1;
  }
}

}  // namespace

std::string expand_kernel_source(std::string_view name) {
  std::set<std::string, std::less<>> seen;
  std::string out;
  expand(name, seen, out);
  return out;
}

}  // namespace gmmx::rt
