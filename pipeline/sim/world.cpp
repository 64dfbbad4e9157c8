#include "pipeline/sim/world.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "pipeline/sim/procedural_cave.h"
#include "pipeline/sim/procedural_mine.h"

namespace gmmx::sim {
namespace {

constexpr const char* kSubtFile = "subt-cave/cave_world.obj";

World box_room() {
  World w;
  w.name = "box-room";
  w.description = "closed 12 x 8 x 3 m room with a 1 m square floor-to-ceiling pillar at (6, 4)";
  w.mesh = box_mesh(Eigen::Vector3f::Zero(), Eigen::Vector3f(12.0f, 8.0f, 3.0f));
  w.mesh.append(box_mesh(Eigen::Vector3f(5.5f, 3.5f, 0.0f), Eigen::Vector3f(6.5f, 4.5f, 3.0f)));
  w.bounds.min = Eigen::Vector3f::Zero();
  w.bounds.max = Eigen::Vector3f(12.0f, 8.0f, 3.0f);
  w.starts = {{"west", {2.0, 2.0, 1.5}, 0.0}, {"east", {10.0, 6.0, 1.5}, M_PI}, {"north-west", {2.0, 6.0, 1.5}, 0.0}};
  return w;
}

World cave(std::uint64_t seed) {
  CaveConfig cfg;
  cfg.seed = seed;
  ProceduralCave c = generate_cave(cfg);
  World w;
  w.name = "cave";
  w.description = "procedural cave, seed " + std::to_string(seed) +
                  ": 30 x 40 x 6 m, 2-8 m tunnels, junctions, dead ends, a chamber (like the paper's, Sec. VI-A)";
  w.mesh = std::move(c.mesh);
  w.bounds = c.bounds;
  for (std::size_t i = 0; i < c.layout.start_positions.size(); ++i)
    w.starts.push_back({"start" + std::to_string(i), c.layout.start_positions[i].cast<double>(), c.layout.start_yaw_rad[i]});
  return w;
}

/// The procedural mine (procedural_mine.h) with its default config: the bounds are the mine's box,
/// the starts its junction rooms on both levels.
World mine(std::uint64_t seed) {
  MineConfig cfg;
  cfg.seed = seed;
  ProceduralMine m = generate_mine(cfg);
  World w;
  w.name = "mine";
  const Box b = m.bounds;
  char size[96];
  std::snprintf(size, sizeof size, "%.0f x %.0f x %.1f m", double(b.size().x()), double(b.size().y()), double(b.size().z()));
  w.description = "procedural mine, seed " + std::to_string(seed) + ": " + size + ", " + std::to_string(cfg.levels) +
                  " levels joined by ramps, 3-6 m tunnels, junctions, dead ends";
  w.mesh = std::move(m.mesh);
  w.bounds = b;
  for (std::size_t i = 0; i < m.layout.start_positions.size(); ++i)
    w.starts.push_back({m.layout.start_names[i], m.layout.start_positions[i].cast<double>(), m.layout.start_yaw_rad[i]});
  return w;
}

World subt(const std::string& path) {
  World w;
  w.name = "subt";
  w.description = "DARPA SubT virtual cave (osrf/subt cave_world.obj): 400 x 100 x 12 m, 3-8 m tunnels";
  w.mesh = read_mesh(path);
  w.bounds.min = Eigen::Vector3f(10.0f, -50.0f, -3.3f);  // ../shared/data/README.md
  w.bounds.max = Eigen::Vector3f(410.0f, 50.0f, 8.5f);
  // Inside tunnels, at least 2 m from the mesh (found by point queries over the tunnel grid;
  // tests/test_sim_world.cpp checks clearance and enclosure).
  w.starts = {{"west-tunnel", {28.0, 0.0, 2.5}, 0.0},
              {"chamber-100", {100.0, -19.0, 3.5}, 0.0},
              {"chamber-160", {160.0, 21.0, 3.5}, 0.0}};
  return w;
}

/// The evaluation region of the SubT cave (issue 6, Section VI): the paper explores a 30 x 40 x 6 m
/// cave; the SubT cave is a 400 x 100 m lattice of ~4 m tunnels 20 m apart, so its west end, 40 x 40 m
/// (x 10..50, y -20..20) and the mesh's full height, holds two tunnel crossings, dead ends and loops of
/// about the paper's extent. Starts: tunnel centres (>= 2 m clearance, found by point queries), one
/// per tunnel direction.
World subt_west(const std::string& path) {
  World w = subt(path);
  w.name = "subt-west";
  w.description = "40 x 40 x 12 m west end of the SubT cave (x 10..50, y -20..20): the evaluation region";
  w.bounds.min = Eigen::Vector3f(10.0f, -20.0f, -3.3f);
  w.bounds.max = Eigen::Vector3f(50.0f, 20.0f, 8.5f);
  w.starts = {{"center", {30.0, 0.0, 2.5}, 0.0},
              {"south-west", {20.0, -10.0, 2.5}, M_PI / 2.0},
              {"north-east", {40.0, 10.0, 2.5}, -M_PI / 2.0}};
  return w;
}

Eigen::Vector3f vec3(const nlohmann::json& j, const std::string& file, const std::string& what) {
  if (!j.is_array() || j.size() != 3 || !j[0].is_number() || !j[1].is_number() || !j[2].is_number())
    throw io::FormatError(file + ": " + what + " must be an array of 3 numbers");
  return {j[0].get<float>(), j[1].get<float>(), j[2].get<float>()};
}

void read_sidecar(World* w, const std::string& file) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(io::read_file_bytes(file));
  } catch (const nlohmann::json::exception& e) {
    throw io::FormatError(file + ": not valid JSON (" + e.what() + ")");
  }
  try {
    if (j.contains("bounds")) {
      w->bounds.min = vec3(j.at("bounds").at("min"), file, "bounds.min");
      w->bounds.max = vec3(j.at("bounds").at("max"), file, "bounds.max");
      if (w->bounds.empty()) throw io::FormatError(file + ": bounds are empty (max <= min)");
    }
    if (j.contains("starts")) {
      w->starts.clear();
      for (const auto& s : j.at("starts")) {
        StartPose p;
        p.name = s.value("name", "start" + std::to_string(w->starts.size()));
        p.position_m = vec3(s.at("position"), file, "starts[].position").cast<double>();
        p.yaw_rad = s.value("yaw_deg", 0.0) * M_PI / 180.0;
        w->starts.push_back(p);
      }
    }
  } catch (const nlohmann::json::exception& e) {
    throw io::FormatError(file + ": " + e.what());
  }
}

}  // namespace

Pose StartPose::pose() const {
  Pose T = Pose::Identity();
  T.translation() = position_m;
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T;
}

std::optional<std::string> find_shared_data(const std::string& relative) {
  namespace fs = std::filesystem;
  std::vector<fs::path> roots;
  if (const char* env = std::getenv("GMMX_DATA_DIR")) roots.emplace_back(env);
  roots.emplace_back("../shared/data");
  roots.emplace_back("../../shared/data");
  for (const auto& r : roots) {
    std::error_code ec;
    const fs::path p = r / relative;
    if (fs::is_regular_file(p, ec)) return fs::absolute(p, ec).lexically_normal().string();
  }
  return std::nullopt;
}

std::vector<WorldInfo> builtin_worlds() {
  std::vector<WorldInfo> out;
  out.push_back({"cave", "procedural cave (default): 30 x 40 x 6 m, seeded, closed mesh, 3 start poses", true, ""});
  out.push_back({"mine", "procedural mine: 1 x 1 km, 2 levels joined by ramps, 3-6 m tunnels, seeded, closed mesh, 3 start poses",
                 true, ""});
  out.push_back({"box-room", "closed 12 x 8 x 3 m room with a pillar (analytic checks)", true, ""});
  WorldInfo s{"subt", "DARPA SubT virtual cave from ../shared/data/subt-cave/cave_world.obj, 400 x 100 x 12 m", true, ""};
  if (!find_shared_data(kSubtFile)) {
    s.available = false;
    s.missing = std::string("needs ../shared/data/") + kSubtFile + " (or $GMMX_DATA_DIR/" + kSubtFile + ")";
  }
  out.push_back(s);
  WorldInfo west{"subt-west", "40 x 40 x 12 m west end of the SubT cave: the evaluation region, 3 start poses",
                 s.available, s.missing};
  out.push_back(west);
  return out;
}

World load_world(const std::string& name, std::uint64_t seed) {
  if (name == "cave") return cave(seed);
  if (name == "mine") return mine(seed);
  if (name == "box-room") return box_room();
  if (name == "subt" || name == "subt-west") {
    const auto p = find_shared_data(kSubtFile);
    if (!p)
      throw std::invalid_argument("world '" + name + "' needs " + kSubtFile +
                                  " under $GMMX_DATA_DIR, ../shared/data or ../../shared/data; not found");
    return name == "subt" ? subt(*p) : subt_west(*p);
  }
  std::error_code ec;
  if (!std::filesystem::is_regular_file(name, ec))
    throw std::invalid_argument("unknown world '" + name + "': not a built-in (cave, mine, box-room, subt, subt-west) nor a mesh file");
  World w;
  w.name = name;
  w.description = "mesh file " + name;
  w.mesh = read_mesh(name);
  w.mesh.validate(name);
  w.bounds = w.mesh.bounds();
  const std::string sidecar = name + ".world.json";
  if (std::filesystem::is_regular_file(sidecar, ec)) read_sidecar(&w, sidecar);
  return w;
}

}  // namespace gmmx::sim
