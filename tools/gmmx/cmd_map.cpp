// gmmx map: the onboard mapping (planner off) over recorded data, a scan folder with a pose file or
// a ROS bag, writing the link stream, the ledger, a summary with per-stage scan times, a resampled
// map cloud and an OctoMap reconstruction (docs/map.md, "gmmx map").
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <string>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "pipeline/config/config_fields.h"
#include "pipeline/config/config_file.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/gmm_sampling.h"
#include "pipeline/map/link.h"
#include "pipeline/map/octomap_export.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/replay/map_run.h"
#include "pipeline/sim/file_source.h"
#include "tools/gmmx/cli.h"
#include "tools/gmmx/config_option.h"
#ifdef GMMX_HAVE_ROSBAG
#include "pipeline/ros/bag_source.h"
#endif

namespace gmmx::cli {
namespace {

struct MapArgs {
  std::string scans, poses, pose_format = "auto", times;
  double rate_hz = 10.0;
  std::string bag, cloud_topic, pose_topic, fixed_frame, base_frame = "base_link", extrinsic;
  std::string out = "out/map";
  double r_max_m = SensorModel{}.r_max_m;
  int windows = mapping::MappingConfig{}.windows;
  int components = mapping::MappingConfig{}.components;
  std::string keyframe_box;
  std::uint64_t seed = 1;
  std::string box;
  float resolution_m = 0.2f;
  std::size_t cloud_points = 1000000;
  bool realtime = false;
  std::size_t max_frames = 0;
};

/// Cells of the .bt reconstruction above which it is skipped with a message (a dense grid of 2^28
/// cells takes about 1.3 GB): a long drive's extent needs --box or a coarser --resolution.
constexpr double kMaxReconstructionCells = 268435456.0;

std::unique_ptr<sim::Source> open_source(const MapArgs& a) {
  if (!a.scans.empty() == !a.bag.empty()) throw std::invalid_argument("give either --scans DIR|LIST with --poses FILE, or --bag FILE");
  if (!a.scans.empty()) {
    if (a.poses.empty()) throw std::invalid_argument("--scans needs --poses FILE (KITTI or TUM poses, one per scan)");
    sim::PoseFileOptions po;
    po.format = sim::parse_pose_format(a.pose_format);
    po.rate_hz = a.rate_hz;
    po.times_path = a.times;
    return std::make_unique<sim::FileSource>(a.scans, a.poses, po);
  }
#ifdef GMMX_HAVE_ROSBAG
  if (a.cloud_topic.empty()) throw std::invalid_argument("--bag needs --cloud-topic (a sensor_msgs/PointCloud2 topic)");
  ros::BagSourceOptions bo;
  bo.cloud_topic = a.cloud_topic;
  bo.pose_topic = a.pose_topic;
  bo.fixed_frame = a.fixed_frame;
  bo.base_frame = a.base_frame;
  if (!a.extrinsic.empty()) {
    const auto v = parse_numbers(a.extrinsic, 7, "--extrinsic");
    check_coordinates({v[0], v[1], v[2]}, "--extrinsic");
    bo.extrinsic = ros::pose_from_xyz_wxyz(v, "--extrinsic");
  }
  if (bo.pose_topic.empty() && bo.fixed_frame.empty())
    throw std::invalid_argument("--bag needs poses: --pose-topic T, or --fixed-frame F to take them from tf");
  return std::make_unique<ros::BagSource>(a.bag, bo);
#else
  throw std::invalid_argument(
      "--bag: this gmmx was built without ROS bag support (librosbag-dev and libtf2-dev were absent when it was "
      "configured; tools/setup installs them)");
#endif
}

/// The .bt reconstruction of the map over box; returns its description for summary.json.
nlohmann::json write_reconstruction(rt::Runtime& runtime, const GmmMap& map, const Box& box, const MapArgs& a,
                                    const SensorModel& sensor, const std::string& path, bool quiet) {
  nlohmann::json j = {{"path", path},
                      {"box", {box.min.x(), box.min.y(), box.min.z(), box.max.x(), box.max.y(), box.max.z()}},
                      {"resolution_m", a.resolution_m}};
  double cells = 1.0;
  for (int i = 0; i < 3; ++i) cells *= std::ceil(static_cast<double>(box.size()[i]) / static_cast<double>(a.resolution_m)) + 1.0;
  if (cells > kMaxReconstructionCells) {
    const std::string why = "the box needs " + io::short_number(cells) + " cells at " + io::short_number(a.resolution_m) +
                            " m, more than " + io::short_number(kMaxReconstructionCells) +
                            " (give --box or a coarser --resolution)";
    if (!quiet) std::fprintf(stderr, "gmmx map: %s skipped: %s\n", path.c_str(), why.c_str());
    j["skipped"] = why;
    return j;
  }
  LocalGridConfig gc;
  gc.resolution_m = a.resolution_m;
  LocalGrid grid = LocalGrid::covering(box, gc, sensor);
  ReconstructionOptions ro;
  ro.seed = a.seed;
  const auto t0 = std::chrono::steady_clock::now();
  const ReconstructionStats st = reconstruct_region(runtime, map, grid, ro);
  j["leaves"] = write_octomap(path, grid.view(), sensor);
  j["reconstruct_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  j["samples"] = st.samples_occupied + st.samples_free;
  return j;
}

void write_outputs(rt::Runtime& runtime, const replay::MapRun& run, const replay::MapRunSummary& s, const MapArgs& a,
                   const nlohmann::json& source_info, bool quiet) {
  namespace fs = std::filesystem;
  const fs::path out(a.out);
  const auto& keyframes = run.keyframes();
  save_map((out / "map.gmmx").string(), keyframes);
  {
    std::ofstream f(out / "ledger.csv");
    run.ledger().write_csv(f);
    if (!f) throw std::runtime_error("cannot write " + (out / "ledger.csv").string());
  }
  nlohmann::json j = s.to_json();
  if (!source_info.is_null()) j["bag"] = source_info;
  const SensorModel& sensor = run.config().onboard.sensor;
  j["config"] = {{"r_max_m", sensor.r_max_m},
                 {"windows", run.config().onboard.mapping.windows},
                 {"components", run.config().onboard.mapping.components},
                 {"keyframe_half_extent_m",
                  {run.config().onboard.map.keyframe_half_extent_m.x(), run.config().onboard.map.keyframe_half_extent_m.y(),
                   run.config().onboard.map.keyframe_half_extent_m.z()}},
                 {"seed", a.seed},
                 {"realtime", a.realtime},
                 {"backend", runtime.describe()}};
  if (run.onboard() && !keyframes.empty()) {
    const GmmMap& map = run.onboard()->gmm_map();
    write_map_cloud(runtime, keyframes, a.cloud_points, a.seed, (out / "map_cloud.ply").string());
    const Box box = a.box.empty() ? replay::map_extent(map, sensor.r_max_m, a.resolution_m) : parse_box(a.box);
    j["reconstruction"] = write_reconstruction(runtime, map, box, a, sensor, (out / "map.bt").string(), quiet);
  }
  io::write_file_bytes((out / "summary.json").string(), j.dump(2) + "\n");
  io::write_file_bytes((out / "config.json").string(), config::dump(run.config()));
}

void print_stage_table(const replay::MapRunSummary& s) {
  std::printf("  %-16s %7s %9s %9s %9s %10s\n", "per scan", "scans", "p50 ms", "p95 ms", "max ms", "total s");
  for (const auto& st : s.stages)
    std::printf("  %-16s %7zu %9.3f %9.3f %9.3f %10.3f\n", st.name.c_str(), st.scans, 1e3 * st.p50_s, 1e3 * st.p95_s,
                1e3 * st.max_s, st.total_s);
}

const Command kMap{
    "map", "map recorded scans (a folder with a pose file, or a ROS bag) with the onboard GMM mapping",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto a = std::make_shared<MapArgs>();
      sub.add_option("--scans", a->scans, "directory of scans (.pcd/.ply/.xyz/.bin, by name) or a list file");
      sub.add_option("--poses", a->poses, "pose file, one sensor pose T_W_S per scan");
      sub.add_option("--pose-format", a->pose_format, "kitti (3x4 [R|t] per line), tum (t x y z qx qy qz qw) or auto")
          ->check(CLI::IsMember({"auto", "kitti", "tum"}))
          ->capture_default_str();
      sub.add_option("--times", a->times, "KITTI: times.txt, one time per scan (default: k / --rate)");
      sub.add_option("--rate", a->rate_hz, "KITTI without --times: scans per second")->check(positive_number())->capture_default_str();
      sub.add_option("--bag", a->bag, "ROS 1 bag with sensor_msgs/PointCloud2 scans");
      sub.add_option("--cloud-topic", a->cloud_topic, "bag: the PointCloud2 topic");
      sub.add_option("--pose-topic", a->pose_topic,
                     "bag: poses from nav_msgs/Odometry, geometry_msgs/PoseStamped or PoseWithCovarianceStamped "
                     "(interpolated at each cloud's stamp; the sensor's pose unless --extrinsic)");
      sub.add_option("--fixed-frame", a->fixed_frame, "bag: poses from tf and tf_static, cloud frame in this frame");
      sub.add_option("--base-frame", a->base_frame, "bag: the tf frame --extrinsic is relative to")->capture_default_str();
      sub.add_option("--extrinsic", a->extrinsic,
                     "x,y,z,qw,qx,qy,qz: sensor pose in the base frame (pose topic's frame, or --base-frame when the "
                     "cloud frame is not in tf)");
      sub.add_option("--out", a->out, "output directory")->capture_default_str();
      sub.add_option("--r-max", a->r_max_m, "mapping range r_max, m (Sec. IV-A)")->check(positive_number())->capture_default_str();
      sub.add_option("--windows", a->windows, "EM windows per scan (W)")->check(CLI::Range(1, 100000))->capture_default_str();
      sub.add_option("--components", a->components, "components per window (M)")->check(CLI::Range(1, 100000))->capture_default_str();
      sub.add_option("--keyframe-box", a->keyframe_box, "hx,hy,hz: keyframe box half-extents, m (default 2,2,1)");
      sub.add_option("--seed", a->seed, "seed of the EM initialisation and the resampling")->capture_default_str();
      sub.add_option("--box", a->box, "xmin,ymin,zmin,xmax,ymax,zmax of the map.bt reconstruction (default: the map's extent)");
      sub.add_option("--resolution", a->resolution_m, "voxel edge of map.bt, m")->check(positive_number())->capture_default_str();
      sub.add_option("--cloud-points", a->cloud_points, "points of map_cloud.ply (0: none)")->capture_default_str();
      sub.add_flag("--realtime", a->realtime,
                   "replay at the recording's rate, dropping frames that arrive while mapping is busy");
      sub.add_option("--max-frames", a->max_frames, "stop after this many frames (0: all)")->capture_default_str();
      auto config_file = std::make_shared<ConfigFileOption>(sub);
      return [a, config_file, &globals]() -> int {
        replay::MapRunConfig cfg;
        config_file->load(cfg);
        const auto given = [&](const char* name) { return config_file->given(name); };
        if (given("--seed")) cfg.onboard.seed = a->seed;
        if (given("--r-max")) cfg.onboard.sensor.r_max_m = a->r_max_m;
        if (given("--windows")) cfg.onboard.mapping.windows = a->windows;
        if (given("--components")) cfg.onboard.mapping.components = a->components;
        if (given("--keyframe-box")) {
          const auto v = parse_numbers(a->keyframe_box, 3, "--keyframe-box");
          cfg.onboard.map.keyframe_half_extent_m = Eigen::Vector3d(v[0], v[1], v[2]);
        }
        if (given("--realtime")) cfg.realtime = a->realtime;
        if (given("--max-frames")) cfg.max_frames = a->max_frames;
        if (config_file->dump(cfg)) return 0;
        a->seed = cfg.onboard.seed;  // the map cloud and map.bt resample with the run's seed
        a->realtime = cfg.realtime;
        if (!a->box.empty()) parse_box(a->box);  // refused before mapping, not after
        rt::Runtime runtime(globals.runtime_options());
        replay::MapRun run(runtime, cfg);
        std::unique_ptr<sim::Source> source = open_source(*a);
        std::filesystem::create_directories(a->out);

        const bool bar = !globals.quiet && isatty(fileno(stderr)) != 0;
        auto progress = [&](const replay::MapProgress& p) {
          if (!bar) return;
          if (p.frames_total && *p.frames_total > 0) {
            const int width = 30;
            const double frac = std::min(1.0, static_cast<double>(p.frames_read) / static_cast<double>(*p.frames_total));
            const int filled = static_cast<int>(frac * width);
            std::fprintf(stderr, "\r[%.*s%*s] %zu/%zu scans  %zu keyframes  %.1f kB   ", filled,
                         "##############################", width - filled, "", p.frames_read, *p.frames_total,
                         p.keyframes, static_cast<double>(p.bytes_sent) / 1e3);
          } else {
            std::fprintf(stderr, "\r%zu scans  %zu keyframes  %.1f kB   ", p.frames_read, p.keyframes,
                         static_cast<double>(p.bytes_sent) / 1e3);
          }
        };
        const replay::MapRunSummary s = run.run(*source, progress);
        if (bar) std::fprintf(stderr, "\n");
        nlohmann::json source_info;
        bool recovered = false;
#ifdef GMMX_HAVE_ROSBAG
        if (const auto* bag = dynamic_cast<const ros::BagSource*>(source.get())) {
          recovered = bag->recovered();
          source_info = {{"recovered", recovered},
                         {"skipped_outside_poses", bag->skipped_outside_poses()},
                         {"dropped_non_finite", bag->dropped_non_finite()},
                         {"last_stamp_s", bag->last_stamp_s()}};
          if (bag->skipped_outside_poses() > 0 && !globals.quiet)
            std::fprintf(stderr, "gmmx map: %zu clouds skipped: their stamps lie outside the poses\n",
                         bag->skipped_outside_poses());
        }
#endif
        write_outputs(runtime, run, s, *a, source_info, globals.quiet);
        if (!globals.quiet) {
          std::printf("%s\n", s.source.c_str());
          std::printf("  %zu scans mapped of %zu read%s, %zu keyframes, %zu components\n", s.scans, s.frames_read,
                      a->realtime ? (", " + std::to_string(s.frames_dropped) + " dropped (real time)").c_str() : "",
                      s.keyframes, s.components);
          std::printf("  sent %.1f kB, raw scans would be %.1f kB; %.2f s wall (%.2f s reading)\n",
                      static_cast<double>(s.bytes_sent) / 1e3, static_cast<double>(s.bytes_raw) / 1e3, s.wall_s, s.read_s);
          print_stage_table(s);
          std::printf("  outputs in %s\n", a->out.c_str());
        }
        if (!s.error.empty())
          std::fprintf(stderr, "gmmx map: stopped: %s (the outputs hold the %zu scans mapped before)\n", s.error.c_str(),
                       s.scans);
        if (recovered)
          std::fprintf(stderr,
                       "gmmx map: stopped: %s has no index (cut off or not closed): mapped the %zu clouds of its complete "
                       "chunks, up to stamp %.9f s\n",
                       a->bag.c_str(), s.scans, s.t_last_s);
        if (!s.error.empty() || recovered) return 2;
        return 0;
      };
    }};

}  // namespace
}  // namespace gmmx::cli
