// gmmx sim: one simulated LiDAR scan in a world, written to a point cloud file.
// gmmx worlds: the built-in worlds with their size, bounds and start poses.
#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/sim/lidar.h"
#include "pipeline/sim/world.h"
#include "tools/gmmx/cli.h"

namespace gmmx::cli {
namespace {

struct SimArgs {
  std::string world = "cave";
  std::uint64_t seed = 1;
  std::string pose;
  int start = 0;
  std::string out;
  std::string pcd_encoding = "binary";
  bool world_frame = false;
  sim::LidarConfig lidar;
  std::uint64_t frame = 0;
};

const Command kSim{
    "sim", "simulate one LiDAR scan in a world and write it to a .pcd/.ply/.xyz/.bin file",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto a = std::make_shared<SimArgs>();
      sub.add_option("--world", a->world, "built-in world (cave, mine, box-room, subt, subt-west; see `gmmx worlds`) or a .obj/.ply mesh")
          ->capture_default_str();
      sub.add_option("--seed", a->seed, "procedural cave and mine seed")->capture_default_str();
      sub.add_option("--pose", a->pose, "sensor pose x,y,z,yaw_deg in the world frame (default: the world's --start)");
      sub.add_option("--start", a->start, "index of the world's declared start pose")->capture_default_str();
      sub.add_option("--out", a->out, "output point cloud (.pcd, .ply, .xyz, .bin, optionally .bz2)")->required();
      sub.add_option("--pcd-encoding", a->pcd_encoding, "PCD DATA encoding")
          ->check(CLI::IsMember({"ascii", "binary", "binary_compressed"}))
          ->capture_default_str();
      sub.add_flag("--world-frame", a->world_frame, "write points in the world frame instead of the sensor frame");
      sub.add_option("--beams", a->lidar.beams, "LiDAR beams")->capture_default_str();
      sub.add_option("--elevation-min", a->lidar.elevation_min_deg, "lowest beam elevation, deg")->capture_default_str();
      sub.add_option("--elevation-max", a->lidar.elevation_max_deg, "highest beam elevation, deg")->capture_default_str();
      sub.add_option("--azimuth-samples", a->lidar.azimuth_samples, "columns per revolution")->capture_default_str();
      sub.add_option("--max-range", a->lidar.max_range_m, "physical maximum range, m")->capture_default_str();
      sub.add_option("--min-range", a->lidar.min_range_m, "blind zone, m")->capture_default_str();
      sub.add_option("--noise", a->lidar.range_noise_std_m, "range noise standard deviation, m")->capture_default_str();
      sub.add_option("--noise-seed", a->lidar.seed, "range noise seed")->capture_default_str();
      sub.add_option("--frame", a->frame, "frame number keying the noise")->capture_default_str();
      return [a, &globals] {
        const sim::World world = sim::load_world(a->world, a->seed);
        Pose T_W_S;
        if (!a->pose.empty()) {
          const auto v = parse_numbers(a->pose, 4, "--pose");
          check_coordinates({v[0], v[1], v[2]}, "--pose");
          sim::StartPose s{"--pose", {v[0], v[1], v[2]}, v[3] * M_PI / 180.0};
          T_W_S = s.pose();
        } else {
          if (world.starts.empty())
            throw std::invalid_argument("world " + world.name + " declares no start pose: give --pose x,y,z,yaw_deg");
          if (a->start < 0 || a->start >= static_cast<int>(world.starts.size()))
            throw std::invalid_argument("--start " + std::to_string(a->start) + ": world " + world.name + " has " +
                                        std::to_string(world.starts.size()) + " start poses");
          T_W_S = world.starts[static_cast<std::size_t>(a->start)].pose();
        }
        const sim::RayCaster caster(world.mesh);
        const sim::Lidar lidar(a->lidar);
        const rt::ThreadBudget budget(globals.runtime_options().threads);
        const Frame f = lidar.scan(caster, T_W_S, 0.0, a->frame, &budget);
        io::PointCloud cloud;
        cloud.points = a->world_frame ? Points((T_W_S.cast<float>() * f.points.colwise().homogeneous()).eval())
                                      : f.points;
        io::write_point_cloud(a->out, cloud, io::parse_pcd_encoding(a->pcd_encoding));
        float r_min = std::numeric_limits<float>::infinity(), r_max = 0.0f;
        for (Eigen::Index i = 0; i < f.points.cols(); ++i) {
          const float r = f.points.col(i).norm();
          r_min = std::min(r_min, r);
          r_max = std::max(r_max, r);
        }
        const float clearance = caster.closest_distance(T_W_S.translation().cast<float>());
        const Eigen::Vector3d p = T_W_S.translation();
        if (!globals.quiet) {
          std::printf("world %s: %zu triangles\n", world.name.c_str(), world.mesh.num_triangles());
          std::printf("pose %.3f %.3f %.3f yaw %.1f deg, clearance %.2f m%s\n", p.x(), p.y(), p.z(),
                      std::atan2(T_W_S.linear()(1, 0), T_W_S.linear()(0, 0)) * 180.0 / M_PI,
                      static_cast<double>(clearance),
                      world.bounds.contains(p.cast<float>()) ? "" : " (outside the world's bounds)");
          std::printf("scan: %d rays, %ld returns (%.2f-%.2f m), %ld no-returns -> %s (%s frame)\n",
                      lidar.config().rays(), static_cast<long>(f.points.cols()), static_cast<double>(r_min),
                      static_cast<double>(r_max), static_cast<long>(f.no_return_dirs.cols()), a->out.c_str(),
                      a->world_frame ? "world" : "sensor");
        }
        return 0;
      };
    }};

const Command kWorlds{"worlds", "list the built-in simulation worlds (size, bounds, start poses)",
                      [](CLI::App& sub, const Globals&) -> std::function<int()> {
                        auto seed = std::make_shared<std::uint64_t>(1);
                        sub.add_option("--seed", *seed, "procedural cave and mine seed")->capture_default_str();
                        return [seed] {
                          for (const auto& info : sim::builtin_worlds()) {
                            std::printf("%s: %s\n", info.name.c_str(), info.description.c_str());
                            if (!info.available) {
                              std::printf("  unavailable: %s\n", info.missing.c_str());
                              continue;
                            }
                            const sim::World w = sim::load_world(info.name, *seed);
                            const Box b = w.bounds;
                            std::printf("  size %.1f x %.1f x %.1f m, bounds [%.1f, %.1f] x [%.1f, %.1f] x [%.1f, %.1f]\n",
                                        double(b.size().x()), double(b.size().y()), double(b.size().z()),
                                        double(b.min.x()), double(b.max.x()), double(b.min.y()), double(b.max.y()),
                                        double(b.min.z()), double(b.max.z()));
                            std::printf("  mesh %zu vertices, %zu triangles, %zu open/non-manifold edges\n",
                                        w.mesh.num_vertices(), w.mesh.num_triangles(), w.mesh.non_manifold_edges());
                            for (std::size_t i = 0; i < w.starts.size(); ++i) {
                              const auto& s = w.starts[i];
                              std::printf("  start %zu (%s): %.2f, %.2f, %.2f yaw %.1f deg\n", i, s.name.c_str(),
                                          s.position_m.x(), s.position_m.y(), s.position_m.z(),
                                          s.yaw_rad * 180.0 / M_PI);
                            }
                          }
                          return 0;
                        };
                      }};

}  // namespace
}  // namespace gmmx::cli
