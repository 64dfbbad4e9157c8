// The input policy: see input_limits.h and docs/input.md.
#include "pipeline/io/input_limits.h"

#include <cmath>
#include <cstdio>
#include <limits>

namespace gmmx::io {
namespace {

InputLimits& current() {
  static InputLimits limits;
  return limits;
}

}  // namespace

void InputLimits::validate() const {
  if (max_points == 0 || max_bytes == 0 || max_components == 0)
    throw std::invalid_argument("InputLimits: max_points, max_bytes and max_components must be positive");
  if (!(max_coordinate_m > 0.0) || !std::isfinite(max_coordinate_m) ||
      max_coordinate_m > static_cast<double>(std::numeric_limits<float>::max()))
    throw std::invalid_argument("InputLimits: max_coordinate_m must be positive and within float32 range");
}

const InputLimits& input_limits() { return current(); }

void set_input_limits(const InputLimits& limits) {
  limits.validate();
  current() = limits;
}

bool to_coordinate(double v, float* out) {
  // Range check in double first: the float conversion of a double beyond FLT_MAX is undefined.
  if (!(std::abs(v) <= current().max_coordinate_m)) return false;
  *out = static_cast<float>(v);
  return std::abs(static_cast<double>(*out)) <= current().max_coordinate_m;
}

bool is_coordinate(double v) { return std::abs(v) <= current().max_coordinate_m; }

void check_count(std::size_t count, std::size_t available, std::size_t min_bytes_each, std::size_t maximum,
                 const char* limit_name, const std::string& file, const std::string& what) {
  if (min_bytes_each > 0 && count > available / min_bytes_each)
    throw FormatError(file + ": " + std::to_string(count) + " " + what + ": more than the " + std::to_string(available) +
                      " bytes left could hold (at least " + std::to_string(min_bytes_each) + " bytes each)");
  if (limit_name != nullptr && count > maximum)
    throw FormatError(file + ": " + std::to_string(count) + " " + what + ": more than the input limit " + limit_name +
                      " = " + std::to_string(maximum));
}

std::string gmm_counts_problem(std::uint64_t support, std::size_t components) {
  const InputLimits& l = current();
  if (components > l.max_components)
    return std::to_string(components) + " components: more than the input limit max_components = " +
           std::to_string(l.max_components);
  if (support > l.max_points)
    return "support " + std::to_string(support) + " points: more than the input limit max_points = " +
           std::to_string(l.max_points) + " (a mixture is fitted on one scan)";
  if (components > 0 && support == 0) return "support 0 with components present";
  return {};
}

std::string short_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

std::string printable(std::string_view token) {
  constexpr std::size_t kMaxShown = 40;
  std::string out;
  for (std::size_t i = 0; i < token.size() && i < kMaxShown; ++i) {
    const auto c = static_cast<unsigned char>(token[i]);
    if (c >= 0x20 && c < 0x7f && c != '\\') {
      out += static_cast<char>(c);
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    }
  }
  if (token.size() > kMaxShown) out += "...";
  return out;
}

}  // namespace gmmx::io
