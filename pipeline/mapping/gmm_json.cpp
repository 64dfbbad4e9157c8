#include "pipeline/mapping/gmm_json.h"

#include <array>
#include <cmath>
#include <fstream>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/mapping/gmm_ops.h"

namespace gmmx::mapping {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& where, const std::string& what) { throw GmmJsonError(where + ": " + what); }

const json& field(const json& j, const char* key, const std::string& where) {
  if (!j.is_object()) fail(where, "expected an object");
  const auto it = j.find(key);
  if (it == j.end()) fail(where, std::string("missing field \"") + key + "\"");
  return *it;
}

double number(const json& j, const std::string& where) {
  if (!j.is_number()) fail(where, "expected a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) fail(where, "not finite");
  return v;
}

float float_number(const json& j, const std::string& where) {
  const double v = number(j, where);
  if (std::abs(v) > 3.0e38) fail(where, "out of float32 range");
  return static_cast<float>(v);
}

template <std::size_t N>
std::array<double, N> numbers(const json& j, const std::string& where) {
  if (!j.is_array() || j.size() != N) fail(where, "expected an array of " + std::to_string(N) + " numbers");
  std::array<double, N> out{};
  for (std::size_t i = 0; i < N; ++i) out[i] = number(j[i], where + "[" + std::to_string(i) + "]");
  return out;
}

}  // namespace

json gmm_to_json(const Gmm& gmm) {
  json comps = json::array();
  for (const auto& c : gmm.components)
    comps.push_back({{"weight", c.weight},
                     {"mean", {c.mean[0], c.mean[1], c.mean[2]}},
                     {"cov", {c.cov[0], c.cov[1], c.cov[2], c.cov[3], c.cov[4], c.cov[5]}}});
  return {{"support", gmm.support}, {"components", comps}};
}

json keyframe_to_json(const Keyframe& k) {
  const Eigen::Quaterniond q(k.T_W_S.linear());
  const Eigen::Vector3d t = k.T_W_S.translation();
  return {{"format", "gmmx-keyframe"},
          {"version", 1},
          {"id", k.id},
          {"t", k.t},
          {"T_W_S", {{"translation", {t.x(), t.y(), t.z()}}, {"quaternion_wxyz", {q.w(), q.x(), q.y(), q.z()}}}},
          {"occupied", gmm_to_json(k.occupied)},
          {"free", gmm_to_json(k.free)}};
}

Gmm gmm_from_json(const json& j, const std::string& where) {
  Gmm g;
  const json& support = field(j, "support", where);
  if (!support.is_number_unsigned() && !(support.is_number_integer() && support.get<std::int64_t>() >= 0))
    fail(where + ".support", "expected a non-negative integer");
  g.support = support.get<std::uint64_t>();
  const json& comps = field(j, "components", where);
  if (!comps.is_array()) fail(where + ".components", "expected an array");
  if (auto p = io::gmm_counts_problem(g.support, comps.size()); !p.empty()) fail(where, p);
  for (std::size_t m = 0; m < comps.size(); ++m) {
    const std::string w = where + ".components[" + std::to_string(m) + "]";
    GaussianComponent c{};
    c.weight = float_number(field(comps[m], "weight", w), w + ".weight");
    const auto mean = numbers<3>(field(comps[m], "mean", w), w + ".mean");
    const auto cov = numbers<6>(field(comps[m], "cov", w), w + ".cov");
    for (int i = 0; i < 3; ++i) c.mean[i] = static_cast<float>(mean[static_cast<std::size_t>(i)]);
    for (int i = 0; i < 6; ++i) c.cov[i] = static_cast<float>(cov[static_cast<std::size_t>(i)]);
    g.components.push_back(c);
  }
  try {
    validate_gmm(g, where);
  } catch (const std::invalid_argument& e) {
    throw GmmJsonError(e.what());
  }
  return g;
}

Keyframe keyframe_from_json(const json& j) {
  if (!j.is_object()) fail("keyframe", "expected a JSON object");
  const json& format = field(j, "format", "keyframe");
  if (!format.is_string() || format.get<std::string>() != "gmmx-keyframe")
    fail("keyframe.format", "expected \"gmmx-keyframe\"");
  const json& version = field(j, "version", "keyframe");
  if (!version.is_number_integer() || version.get<int>() != 1) fail("keyframe.version", "only version 1 is supported");
  Keyframe k;
  const json& id = field(j, "id", "keyframe");
  if (!id.is_number_unsigned() && !(id.is_number_integer() && id.get<std::int64_t>() >= 0))
    fail("keyframe.id", "expected a non-negative integer");
  k.id = id.get<std::uint64_t>();
  k.t = number(field(j, "t", "keyframe"), "keyframe.t");
  const json& pose = field(j, "T_W_S", "keyframe");
  const auto t = numbers<3>(field(pose, "translation", "keyframe.T_W_S"), "keyframe.T_W_S.translation");
  const auto q = numbers<4>(field(pose, "quaternion_wxyz", "keyframe.T_W_S"), "keyframe.T_W_S.quaternion_wxyz");
  Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
  if (std::abs(quat.norm() - 1.0) > 1e-6) fail("keyframe.T_W_S.quaternion_wxyz", "not a unit quaternion");
  quat.normalize();
  k.T_W_S = Pose::Identity();
  k.T_W_S.linear() = quat.toRotationMatrix();
  k.T_W_S.translation() = Eigen::Vector3d(t[0], t[1], t[2]);
  for (int a = 0; a < 3; ++a)
    if (!io::is_coordinate(t[static_cast<std::size_t>(a)]))
      fail("keyframe.T_W_S.translation", "beyond the input limit max_coordinate_m = " +
                                             io::short_number(io::input_limits().max_coordinate_m) + " m");
  k.occupied = gmm_from_json(field(j, "occupied", "keyframe"), "keyframe.occupied");
  k.free = gmm_from_json(field(j, "free", "keyframe"), "keyframe.free");
  return k;
}

void write_keyframe_json(const std::string& path, const Keyframe& keyframe, const json& fit) {
  json j = keyframe_to_json(keyframe);
  // Refuse what the reader would refuse (JSON has no NaN: nlohmann writes null for it).
  try {
    (void)keyframe_from_json(j);
  } catch (const GmmJsonError& e) {
    throw std::invalid_argument("write_keyframe_json: " + path + ": " + e.what());
  }
  if (!fit.is_null()) j["fit"] = fit;
  io::write_file_bytes(path, j.dump(2) + "\n");
}

Keyframe read_keyframe_json(const std::string& path) {
  std::string text;
  try {
    text = io::read_file_bytes(path);  // bounded by input_limits().max_bytes
  } catch (const io::FormatError& e) {
    throw std::runtime_error(e.what());
  }
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw GmmJsonError(path + ": not valid JSON: " + e.what());
  }
  try {
    return keyframe_from_json(j);
  } catch (const GmmJsonError& e) {
    throw GmmJsonError(path + ": " + e.what());
  }
}

}  // namespace gmmx::mapping
