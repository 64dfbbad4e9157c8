#pragma once
// Config structs <-> JSON, strictly: every field of a struct is listed once, in a specialisation of
// ConfigFields<T> (pipeline/config/config_fields.h), and the same list drives writing (to_json) and
// reading (from_json). Reading starts from the values already in the struct (defaults), so a file
// may give only some keys; an unknown key, a value of the wrong type or out of the field's range,
// or an unknown enum name throws std::invalid_argument naming the key by its dotted path
// ("onboard.planner.alpha"). Enums are their names (EnumNames<E>), Eigen vectors arrays, Box
// {"min": [x, y, z], "max": [...]}, std::optional null or its value.
//
// A new config struct needs one ConfigFields specialisation:
//   template <> struct ConfigFields<MyConfig> {
//     template <class V> static void visit(V& v, MyConfig& c) { v("rate_hz", c.rate_hz); v("grid", c.grid); }
//   };

#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "pipeline/types.h"

namespace gmmx::config {

/// Specialise with `template <class V> static void visit(V& v, T& c)` calling v("key", c.field) for
/// every field of T.
template <class T>
struct ConfigFields;

/// Specialise with `static T parse(const std::string&)` (throws std::invalid_argument) and
/// `static std::string name(T)` for every enum that appears in a config.
template <class E>
struct EnumNames;

namespace detail {

template <class T>
struct IsOptional : std::false_type {};
template <class T>
struct IsOptional<std::optional<T>> : std::true_type {};
template <class T>
struct IsVector : std::false_type {};
template <class T>
struct IsVector<std::vector<T>> : std::true_type {};
template <class T>
struct IsEigenVector : std::false_type {};
template <class S, int N>
struct IsEigenVector<Eigen::Matrix<S, N, 1>> : std::true_type {};

inline std::string join(const std::string& path, const std::string& key) { return path.empty() ? key : path + "." + key; }

[[noreturn]] inline void fail(const std::string& path, const std::string& what) {
  throw std::invalid_argument((path.empty() ? std::string("config") : path) + ": " + what);
}

inline std::string type_of(const nlohmann::json& j) {
  if (j.is_number_integer() || j.is_number_unsigned()) return "an integer";
  if (j.is_number_float()) return "a fractional number";
  if (j.is_boolean()) return "a boolean";
  if (j.is_string()) return "a string";
  if (j.is_array()) return "an array";
  if (j.is_object()) return "an object";
  return "null";
}

template <class T>
void read(const nlohmann::json& j, const std::string& path, T& value);
template <class T>
nlohmann::json write(const T& value);

/// Visitor that reads the listed keys of one JSON object and rejects the others.
class Reader {
 public:
  Reader(const nlohmann::json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_object()) fail(path_, "expected an object, got " + type_of(j_));
  }
  template <class T>
  void operator()(const char* key, T& value) {
    seen_.insert(key);
    if (const auto it = j_.find(key); it != j_.end()) read(*it, join(path_, key), value);
  }
  void finish() const {
    for (const auto& item : j_.items())
      if (!seen_.count(item.key())) fail(join(path_, item.key()), "unknown key");
  }

 private:
  const nlohmann::json& j_;
  std::string path_;
  std::set<std::string, std::less<>> seen_;
};

/// Visitor that writes every listed key.
class Writer {
 public:
  template <class T>
  void operator()(const char* key, const T& value) {
    j_[key] = write(value);
  }
  nlohmann::json take() { return std::move(j_); }

 private:
  nlohmann::json j_ = nlohmann::json::object();
};

template <class T>
void read(const nlohmann::json& j, const std::string& path, T& value) {
  if constexpr (std::is_same_v<T, bool>) {
    if (!j.is_boolean()) fail(path, "expected true or false, got " + type_of(j));
    value = j.get<bool>();
  } else if constexpr (std::is_integral_v<T>) {
    if (!j.is_number_integer() && !j.is_number_unsigned()) fail(path, "expected an integer, got " + type_of(j));
    if (j.is_number_unsigned()) {
      const auto v = j.get<std::uint64_t>();
      if (v > static_cast<std::uint64_t>(std::numeric_limits<T>::max())) fail(path, std::to_string(v) + " is out of range");
      value = static_cast<T>(v);
    } else {
      const auto v = j.get<std::int64_t>();
      if (std::is_unsigned_v<T> && v < 0) fail(path, "expected a non-negative integer, got " + std::to_string(v));
      if constexpr (std::is_signed_v<T>)
        if (v < static_cast<std::int64_t>(std::numeric_limits<T>::min()) ||
            v > static_cast<std::int64_t>(std::numeric_limits<T>::max()))
          fail(path, std::to_string(v) + " is out of range");
      value = static_cast<T>(v);
    }
  } else if constexpr (std::is_floating_point_v<T>) {
    if (!j.is_number()) fail(path, "expected a number, got " + type_of(j));
    const double v = j.get<double>();
    if (!(std::abs(v) <= static_cast<double>(std::numeric_limits<T>::max())))
      fail(path, "is out of range for " + std::string(sizeof(T) == 4 ? "float32" : "double"));
    value = static_cast<T>(v);
  } else if constexpr (std::is_enum_v<T>) {
    if (!j.is_string()) fail(path, "expected a name (string), got " + type_of(j));
    try {
      value = EnumNames<T>::parse(j.get<std::string>());
    } catch (const std::invalid_argument& e) {
      fail(path, e.what());
    }
  } else if constexpr (std::is_same_v<T, std::string>) {
    if (!j.is_string()) fail(path, "expected a string, got " + type_of(j));
    value = j.get<std::string>();
  } else if constexpr (IsEigenVector<T>::value) {
    if (!j.is_array() || j.size() != static_cast<std::size_t>(T::RowsAtCompileTime))
      fail(path, "expected an array of " + std::to_string(T::RowsAtCompileTime) + " numbers");
    for (Eigen::Index i = 0; i < T::RowsAtCompileTime; ++i)
      read(j[static_cast<std::size_t>(i)], path + "[" + std::to_string(i) + "]", value[i]);
  } else if constexpr (IsOptional<T>::value) {
    if (j.is_null()) {
      value.reset();
    } else {
      typename T::value_type v = value.value_or(typename T::value_type{});
      read(j, path, v);
      value = std::move(v);
    }
  } else if constexpr (IsVector<T>::value) {
    if (!j.is_array()) fail(path, "expected an array, got " + type_of(j));
    T out(j.size());
    for (std::size_t i = 0; i < j.size(); ++i) read(j[i], path + "[" + std::to_string(i) + "]", out[i]);
    value = std::move(out);
  } else {
    Reader r(j, path);
    ConfigFields<T>::visit(r, value);
    r.finish();
  }
}

template <class T>
nlohmann::json write(const T& value) {
  if constexpr (std::is_arithmetic_v<T> || std::is_same_v<T, std::string>) {
    return value;
  } else if constexpr (std::is_enum_v<T>) {
    return EnumNames<T>::name(value);
  } else if constexpr (IsEigenVector<T>::value) {
    nlohmann::json a = nlohmann::json::array();
    for (Eigen::Index i = 0; i < T::RowsAtCompileTime; ++i) a.push_back(value[i]);
    return a;
  } else if constexpr (IsOptional<T>::value) {
    return value ? write(*value) : nlohmann::json(nullptr);
  } else if constexpr (IsVector<T>::value) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& v : value) a.push_back(write(v));
    return a;
  } else {
    Writer w;
    T copy = value;  // the field lists take non-const references; configs are small
    ConfigFields<T>::visit(w, copy);
    return w.take();
  }
}

}  // namespace detail

/// Every field of config, nested structs as objects.
template <class T>
nlohmann::json to_json(const T& config) {
  return detail::write(config);
}

/// Overwrites the fields of config that j names; throws std::invalid_argument naming the first
/// unknown key or bad value by its dotted path below `path`. config is unchanged when it throws.
template <class T>
void from_json(const nlohmann::json& j, T& config, const std::string& path = "") {
  T out = config;
  detail::read(j, path, out);
  config = std::move(out);
}

/// Box as {"min": [x, y, z], "max": [x, y, z]}.
template <>
struct ConfigFields<Box> {
  template <class V>
  static void visit(V& v, Box& b) {
    v("min", b.min);
    v("max", b.max);
  }
};

}  // namespace gmmx::config
