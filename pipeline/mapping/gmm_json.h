#pragma once
// JSON form of a keyframe's GMMs (human-readable, for inspection and tools; the compact binary is
// the link format v1 of pipeline/map/link.h). Layout (version 1):
//
//   {"format": "gmmx-keyframe", "version": 1, "id": 0, "t": 0.0,
//    "T_W_S": {"translation": [x, y, z], "quaternion_wxyz": [qw, qx, qy, qz]},   // sensor to world, m
//    "occupied": {"support": N_o, "components": [
//        {"weight": w, "mean": [x, y, z], "cov": [xx, xy, xz, yy, yz, zz]}, ...]},   // world frame, m, m^2
//    "free": {"support": N_f, "components": [...]},
//    "fit": {...}}   // optional, ignored on read: what produced it (gmmx fit writes its summary)
//
// Numbers are written so that every float32 reads back bit-exactly.

#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "pipeline/keyframe.h"

namespace gmmx::mapping {

/// A malformed keyframe JSON: the message names the file (if any) and the offending field.
class GmmJsonError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

nlohmann::json keyframe_to_json(const Keyframe& keyframe);
nlohmann::json gmm_to_json(const Gmm& gmm);

/// Validates everything: format and version, field types and sizes, finite values, weights in
/// [0, 1] summing to 1, SPD covariances, a unit quaternion (within 1e-6; renormalised), and the
/// input policy (pipeline/io/input_limits.h): component counts and supports within InputLimits,
/// translations within max_coordinate_m. Throws GmmJsonError.
Keyframe keyframe_from_json(const nlohmann::json& j);
Gmm gmm_from_json(const nlohmann::json& j, const std::string& where = "gmm");

/// Writes keyframe_to_json(keyframe), plus `fit` if it is not null, to path (2-space indent).
/// Throws std::invalid_argument for a keyframe keyframe_from_json would refuse, io::FormatError
/// (naming the file) if the file cannot be written.
void write_keyframe_json(const std::string& path, const Keyframe& keyframe, const nlohmann::json& fit = nullptr);
/// Throws GmmJsonError (parse errors included) or std::runtime_error if the file cannot be read or
/// is larger than input_limits().max_bytes.
Keyframe read_keyframe_json(const std::string& path);

}  // namespace gmmx::mapping
