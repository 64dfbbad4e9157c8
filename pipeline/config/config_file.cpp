#include "pipeline/config/config_file.h"

#include "pipeline/io/point_cloud_io.h"

namespace gmmx::config {

nlohmann::json read_json_file(const std::string& path) {
  const std::string text = io::read_file_bytes(path);
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    throw std::invalid_argument(path + ": JSON syntax error at byte " + std::to_string(e.byte) + " (" + e.what() + ")");
  }
}

}  // namespace gmmx::config
