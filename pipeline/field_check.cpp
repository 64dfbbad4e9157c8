#include "pipeline/field_check.h"

#include <cmath>
#include <stdexcept>

#include "pipeline/io/input_limits.h"

namespace gmmx {
namespace {

std::string limit_text(const FieldCheck::Limit& l) {
  const std::string number = io::short_number(l.value);
  return l.name.empty() ? number : std::string(l.name) + " = " + number;
}

}  // namespace

std::string FieldCheck::key(std::string_view name) const {
  return path_.empty() ? std::string(name) : path_ + "." + std::string(name);
}

void FieldCheck::fail(std::string_view name, const std::string& what) const {
  throw std::invalid_argument(key(name) + ": " + what);
}

std::string FieldCheck::indexed(std::string_view name, Eigen::Index i) {
  return std::string(name) + "[" + std::to_string(i) + "]";
}

void FieldCheck::in(std::string_view name, double v, Limit lo, Limit hi, const char* ends) const {
  const bool lo_open = ends[0] == '(', hi_open = ends[1] == ')';
  const bool ok = std::isfinite(v) && (lo_open ? v > lo.value : v >= lo.value) && (hi_open ? v < hi.value : v <= hi.value);
  if (ok) return;
  std::string range;
  if (std::isinf(lo.value) && std::isinf(hi.value))
    range = "finite";
  else if (std::isinf(hi.value))
    range = std::string("finite and ") + (lo_open ? "> " : ">= ") + limit_text(lo);
  else if (std::isinf(lo.value))
    range = std::string("finite and ") + (hi_open ? "< " : "<= ") + limit_text(hi);
  else
    range = "in " + std::string(1, ends[0]) + limit_text(lo) + ", " + limit_text(hi) + std::string(1, ends[1]);
  fail(name, "must be " + range + ", got " + io::short_number(v));
}

void FieldCheck::box(std::string_view name, const Box& b) const {
  finite(std::string(name) + ".min", b.min);
  finite(std::string(name) + ".max", b.max);
  for (int a = 0; a < 3; ++a)
    if (!(b.max[a] > b.min[a]))
      fail(name, std::string("must be non-empty: max[") + std::to_string(a) + "] = " + io::short_number(b.max[a]) +
                     " must exceed min[" + std::to_string(a) + "] = " + io::short_number(b.min[a]));
}

}  // namespace gmmx
