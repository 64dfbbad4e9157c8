#pragma once
// Config files: a JSON file read into a config struct through pipeline/config/config_json.h, with
// every error naming the file and the key.

#include <string>

#include <nlohmann/json.hpp>

#include "pipeline/config/config_json.h"

namespace gmmx::config {

/// The JSON document in path. Throws io::FormatError (unreadable file) or std::invalid_argument
/// ("path: JSON syntax error at byte N ...").
nlohmann::json read_json_file(const std::string& path);

/// Overwrites the fields of config that the JSON object in path names (from_json); errors are
/// std::invalid_argument "path: key.path: what".
template <class T>
void load_file(const std::string& path, T& config) {
  const nlohmann::json j = read_json_file(path);
  try {
    from_json(j, config);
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
