#pragma once
// Range checks of config fields, shared by the validate() functions of every config struct, and so
// by every way a config is filled in (code, command-line flags, config files). A failed check throws
// std::invalid_argument "PATH.KEY: must be RANGE, got VALUE": PATH is where the struct sits in the
// config being checked ("onboard.sensor" inside an explore config, the struct's type name when it is
// validated alone, empty for the top level of a config file), KEY the field's name as the config
// file spells it (pipeline/config/config_fields.h).

#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>

#include <Eigen/Core>

#include "pipeline/types.h"

namespace gmmx {

class FieldCheck {
 public:
  /// One end of an interval: a number, or another field's value (named in the message).
  struct Limit {
    Limit(double v) : value(v) {}  // NOLINT: numbers convert implicitly
    Limit(std::string_view field, double v) : value(v), name(field) {}
    double value;
    std::string_view name;
  };
  static constexpr double kInf = std::numeric_limits<double>::infinity();

  explicit FieldCheck(std::string path) : path_(std::move(path)) {}

  /// "PATH.key", or "key" when the path is empty: the path of a nested struct's validate().
  std::string key(std::string_view name) const;
  /// Throws std::invalid_argument "PATH.key: what".
  [[noreturn]] void fail(std::string_view name, const std::string& what) const;

  /// v finite and within [lo, hi] with the ends `ends` gives ("[]", "[)", "(]" or "()"); an infinite
  /// end reads "> lo" / ">= lo" (or "< hi" / "<= hi").
  void in(std::string_view name, double v, Limit lo, Limit hi, const char* ends = "[]") const;
  void finite(std::string_view name, double v) const { in(name, v, -kInf, kInf, "()"); }
  void positive(std::string_view name, double v) const { in(name, v, 0.0, kInf, "()"); }
  void non_negative(std::string_view name, double v) const { in(name, v, 0.0, kInf, "[)"); }
  /// A probability strictly between 0 and 1.
  void probability(std::string_view name, double v) const { in(name, v, 0.0, 1.0, "()"); }

  /// The same per component of an Eigen vector ("key[i]").
  template <class S, int N>
  void finite(std::string_view name, const Eigen::Matrix<S, N, 1>& v) const {
    for (Eigen::Index i = 0; i < v.size(); ++i) finite(indexed(name, i), static_cast<double>(v[i]));
  }
  template <class S, int N>
  void positive(std::string_view name, const Eigen::Matrix<S, N, 1>& v) const {
    for (Eigen::Index i = 0; i < v.size(); ++i) positive(indexed(name, i), static_cast<double>(v[i]));
  }
  template <class S, int N>
  void non_negative(std::string_view name, const Eigen::Matrix<S, N, 1>& v) const {
    for (Eigen::Index i = 0; i < v.size(); ++i) non_negative(indexed(name, i), static_cast<double>(v[i]));
  }

  /// An integer in [lo, hi] (hi: the type's maximum when left out); an end at the type's limit is
  /// not named ("must be >= 1", "must be <= 63").
  template <class T>
    requires std::is_integral_v<T>
  void integer(std::string_view name, T v, std::type_identity_t<T> lo,
               std::type_identity_t<T> hi = std::numeric_limits<T>::max()) const {
    if (v >= lo && v <= hi) return;
    std::string range;
    if (hi == std::numeric_limits<T>::max())
      range = ">= " + std::to_string(lo);
    else if (lo == std::numeric_limits<T>::min())
      range = "<= " + std::to_string(hi);
    else
      range = "in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    fail(name, "must be " + range + ", got " + std::to_string(v));
  }

  /// A box with finite corners and min < max on every axis.
  void box(std::string_view name, const Box& b) const;

  static std::string indexed(std::string_view name, Eigen::Index i);

 private:
  std::string path_;
};

}  // namespace gmmx
