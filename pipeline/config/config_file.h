#pragma once
// Config files: a JSON file read into a config struct through pipeline/config/config_json.h, with
// every error naming the file and the key.

#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "pipeline/config/config_json.h"

namespace gmmx::config {

/// The JSON document in path. Throws io::FormatError (unreadable file) or std::invalid_argument
/// ("path: JSON syntax error at byte N ...").
nlohmann::json read_json_file(const std::string& path);

/// Overwrites the fields of config that the JSON object in path names (from_json), then checks the
/// result with config.validate("") where T has one (every field's range, pipeline/field_check.h), so
/// a value out of range is an error of the file too. Errors are std::invalid_argument
/// "path: key.path: what" (e.g. "explore.json: onboard.sensor.r_max_m: must be finite and > 0, got -1").
template <class T>
void load_file(const std::string& path, T& config) {
  const nlohmann::json j = read_json_file(path);
  try {
    T read = config;
    from_json(j, read);
    if constexpr (requires { read.validate(std::string()); }) read.validate("");
    config = std::move(read);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(path + ": " + e.what());
  }
}

/// to_json(config), indented, with a final newline.
template <class T>
std::string dump(const T& config) {
  return to_json(config).dump(2) + "\n";
}

}  // namespace gmmx::config
