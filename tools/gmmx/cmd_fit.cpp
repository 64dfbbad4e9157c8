// gmmx fit: one LiDAR scan to the occupied and free GMMs of a keyframe (Section IV-A).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/config/config_fields.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/link.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/gmm_json.h"
#include "pipeline/mapping/synthetic_scan.h"
#include "tools/gmmx/cli.h"
#include "tools/gmmx/config_option.h"

namespace gmmx::cli {
namespace {

Pose parse_pose(const std::string& text) {
  const std::vector<double> v = parse_numbers(text, 7, "--pose");
  check_coordinates({v[0], v[1], v[2]}, "--pose");
  // Scaled by the largest component first, so the norm of (1e154, 1e154, 0, 0) cannot overflow.
  Eigen::Vector4d q(v[3], v[4], v[5], v[6]);
  const double scale = q.cwiseAbs().maxCoeff();
  if (!(scale > 0.0)) throw std::invalid_argument("--pose: zero quaternion");
  q /= scale;
  q.normalize();
  Pose T = Pose::Identity();
  T.linear() = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).toRotationMatrix();
  T.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
  return T;
}

std::string window_stats(const std::vector<mapping::WindowSummary>& ws) {
  int lo = 1 << 30, hi = 0, comps = 0, used = 0;
  double sum = 0.0;
  for (const auto& w : ws) {
    comps += w.components;
    if (w.points == 0) continue;
    ++used;
    lo = std::min(lo, w.iterations);
    hi = std::max(hi, w.iterations);
    sum += w.iterations;
  }
  char buf[160];
  if (used == 0) return "no points";
  std::snprintf(buf, sizeof buf, "%d components in %d windows, EM iterations min/mean/max %d/%.1f/%d", comps, used, lo,
                sum / used, hi);
  return buf;
}

nlohmann::json summary_json(const mapping::FitResult& r, const config::FitConfig& cfg, const std::string& source,
                            const std::string& backend) {
  auto windows = [](const std::vector<mapping::WindowSummary>& ws) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& w : ws)
      a.push_back({{"points", w.points},
                   {"components", w.components},
                   {"iterations", w.iterations},
                   {"converged", w.converged},
                   {"mean_log_likelihood", w.mean_log_likelihood}});
    return a;
  };
  return {{"source", source},
          {"backend", backend},
          {"config", config::to_json(cfg)},
          {"dropped_non_finite", r.dropped_non_finite},
          {"dropped_zero_range", r.dropped_zero_range},
          {"occupied_windows", windows(r.occupied_windows)},
          {"free_windows", windows(r.free_windows)},
          {"times_s",
           {{"split", r.times.split_s},
            {"windows", r.times.windows_s},
            {"em", r.times.em_s},
            {"merge", r.times.merge_s},
            {"total", r.times.total_s}}}};
}

struct FitOptions {
  std::string scan;
  bool synthetic = false;
  std::string pose;
  std::string out;
  gmmx::config::FitConfig config;
};

const Command kFit{
    "fit", "fit the occupied and free GMMs of one scan (W windows x M components each) and write the keyframe",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto o = std::make_shared<FitOptions>();
      sub.add_option("scan", o->scan, "point cloud: .pcd (ascii/binary/binary_compressed), .ply, .xyz/.txt, KITTI .bin");
      sub.add_flag("--synthetic", o->synthetic, "use the built-in synthetic VLP-16 scan of a room instead of a file");
      sub.add_option("--pose", o->pose, "sensor pose T_W_S as x,y,z,qw,qx,qy,qz (default: identity)");
      sub.add_option("--out", o->out, "output keyframe: FILE.json (JSON) or FILE.gmmx (link format v1 map file)");
      sub.add_option("--windows", o->config.mapping.windows, "windows W per GMM (paper: 10)")->check(CLI::Range(1, 100000));
      sub.add_option("--components", o->config.mapping.components, "components M per window (paper: 10)")->check(CLI::Range(1, 100000));
      sub.add_option("--rmax", o->config.sensor.r_max_m, "mapping range r_max in m (paper: 5)")->check(positive_number());
      sub.add_option("--tol", o->config.mapping.em.tol, "EM tolerance on the mean log-likelihood change (default 1e-3)")
          ->check(non_negative_number());
      sub.add_option("--max-iter", o->config.mapping.em.max_iter, "EM iteration limit (default 100)")->check(CLI::Range(1, 1000000));
      sub.add_option("--reg-covar", o->config.mapping.em.reg_covar, "added to covariance diagonals, m^2 (default 1e-6)")
          ->check(non_negative_number());
      sub.add_option("--seed", o->config.mapping.em.seed, "seed of the k-means++ initialisation (default 0)");
      sub.add_option("--kmeans-iter", o->config.mapping.em.kmeans_iter, "Lloyd iterations after k-means++ seeding (default 5)")
          ->check(CLI::Range(0, 1000));
      auto config_file = std::make_shared<ConfigFileOption>(sub);
      return [o, config_file, &globals]() -> int {
        config_file->load(o->config);
        if (config_file->dump(o->config)) return 0;
        if (o->synthetic == !o->scan.empty())
          throw std::invalid_argument("give exactly one of SCAN or --synthetic");
        rt::Runtime runtime(globals.runtime_options());
        Frame frame;
        std::string source;
        std::size_t dropped_in_file = 0;
        if (o->synthetic) {
          frame = mapping::synthetic_scan();
          source = "synthetic VLP-16 room";
        } else {
          const auto cloud = io::read_point_cloud(o->scan);
          frame.points = cloud.points;
          dropped_in_file = cloud.dropped_non_finite;
          source = o->scan;
        }
        if (!o->pose.empty()) frame.T_W_S = parse_pose(o->pose);
        const auto r = mapping::fit_scan(runtime, frame, o->config.sensor, o->config.mapping);
        if (!globals.quiet) {
          std::printf("scan: %s: %ld returns, %ld no-return beams; %lu occupied, %lu free points (r_max %.2f m); dropped %lu non-finite, %lu zero-range\n",
                      source.c_str(), static_cast<long>(frame.points.cols()), static_cast<long>(frame.no_return_dirs.cols()),
                      static_cast<unsigned long>(r.occupied.support), static_cast<unsigned long>(r.free.support), o->config.sensor.r_max_m,
                      static_cast<unsigned long>(r.dropped_non_finite + dropped_in_file),
                      static_cast<unsigned long>(r.dropped_zero_range));
          std::printf("backend: %s\n", runtime.describe().c_str());
          std::printf("occupied G: %s; mean log-likelihood %.4f nats/point\n", window_stats(r.occupied_windows).c_str(),
                      r.occupied_mean_log_likelihood());
          std::printf("free F:     %s; mean log-likelihood %.4f nats/point\n", window_stats(r.free_windows).c_str(),
                      r.free_mean_log_likelihood());
          std::printf("time: split %.3f ms, windows %.3f ms, EM %.3f ms, merge %.3f ms, total %.3f ms\n", 1e3 * r.times.split_s,
                      1e3 * r.times.windows_s, 1e3 * r.times.em_s, 1e3 * r.times.merge_s, 1e3 * r.times.total_s);
        }
        if (!o->out.empty()) {
          const Keyframe kf = r.keyframe(frame, 0);
          const std::string ext = std::filesystem::path(o->out).extension().string();
          if (const auto dir = std::filesystem::path(o->out).parent_path(); !dir.empty())
            std::filesystem::create_directories(dir);
          if (ext == ".json") {
            mapping::write_keyframe_json(o->out, kf, summary_json(r, o->config, source, runtime.describe()));
          } else if (ext == ".gmmx") {
            link::save_map(o->out, std::span<const Keyframe>(&kf, 1));
          } else {
            throw std::invalid_argument("--out: unknown extension \"" + ext + "\" (use .json or .gmmx)");
          }
          if (!globals.quiet)
            std::printf("wrote %s (%s, %zu components, %lu bytes)\n", o->out.c_str(),
                        ext == ".json" ? "keyframe JSON" : "link format v1 keyframe",
                        kf.occupied.size() + kf.free.size(),
                        static_cast<unsigned long>(std::filesystem::file_size(o->out)));
        }
        print_profile(globals, runtime);
        return 0;
      };
    }};

}  // namespace
}  // namespace gmmx::cli
