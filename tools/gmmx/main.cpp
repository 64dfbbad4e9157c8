// gmmx: communication-efficient exploration with Gaussian mixture model maps.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <sstream>

#include "pipeline/io/input_limits.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/gmm_sampling.h"
#include "runtime/build_info.h"
#include "tools/gmmx/cli.h"

namespace gmmx::cli {

std::vector<Registered>& registry() {
  static std::vector<Registered> commands;
  return commands;
}

Command::Command(std::string name, std::string description, Setup setup) {
  registry().push_back({std::move(name), std::move(description), std::move(setup)});
}

rt::RuntimeOptions Globals::runtime_options() const {
  rt::RuntimeOptions env = rt::options_from_environment();
  rt::RuntimeOptions o = env;
  if (backend != "auto") o.backend = rt::parse_backend(backend);
  if (device >= 0) o.device = device;
  if (threads > 0) o.threads = threads;
  if (require_opencl) o.strict = true;
  o.quiet = quiet;
  return o;
}

namespace {

/// The whole of s as a double, or false.
bool to_double(const std::string& s, double* v) {
  std::size_t used = 0;
  try {
    *v = std::stod(s, &used);
  } catch (const std::exception&) {
    return false;
  }
  return used == s.size();
}

CLI::Validator bound_validator(bool strictly_positive) {
  return CLI::Validator(
      [strictly_positive](std::string& s) -> std::string {
        double v = 0.0;
        if (!to_double(s, &v) || !std::isfinite(v)) return "'" + io::printable(s) + "' is not a finite number";
        if (strictly_positive ? !(v > 0.0) : !(v >= 0.0))
          return "must be " + std::string(strictly_positive ? "> 0" : ">= 0") + ", got " + io::printable(s);
        return {};
      },
      strictly_positive ? "POSITIVE" : "NONNEGATIVE");
}

}  // namespace

CLI::Validator positive_number() { return bound_validator(true); }
CLI::Validator non_negative_number() { return bound_validator(false); }

std::vector<double> parse_numbers(const std::string& text, std::size_t count, const std::string& option) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    double v = 0.0;
    if (!to_double(item, &v) || !std::isfinite(v))
      throw std::invalid_argument(option + ": '" + io::printable(item) + "' is not a finite number");
    out.push_back(v);
  }
  if (out.size() != count)
    throw std::invalid_argument(option + " expects " + std::to_string(count) + " numbers (comma-separated), got " +
                                std::to_string(out.size()));
  return out;
}

void check_coordinates(const std::vector<double>& values, const std::string& option) {
  for (double v : values)
    if (!io::is_coordinate(v))
      throw std::invalid_argument(option + ": " + io::short_number(v) + " m is beyond +-" +
                                  io::short_number(io::input_limits().max_coordinate_m) +
                                  " m (the input limit max_coordinate_m)");
}

void write_map_cloud(rt::Runtime& runtime, const std::vector<Keyframe>& keyframes, std::size_t points,
                     std::uint64_t seed, const std::string& path) {
  if (points == 0) return;
  std::vector<SampleSource> sources;
  for (const auto& kf : keyframes)
    if (!kf.occupied.empty()) sources.push_back({&kf.occupied, keyframe_stream(kf.id, false)});
  if (sources.empty()) return;
  io::PointCloud cloud;
  cloud.points = sample_gmms(runtime, sources, points, seed).points;
  io::write_point_cloud(path, cloud);
}

Box parse_box(const std::string& text) {
  const std::vector<double> v = parse_numbers(text, 6, "--box");
  check_coordinates(v, "--box");
  Box b;
  b.min = Eigen::Vector3d(v[0], v[1], v[2]).cast<float>();
  b.max = Eigen::Vector3d(v[3], v[4], v[5]).cast<float>();
  if (b.empty()) throw std::invalid_argument("--box: every max must exceed its min");
  return b;
}

sim::StartPose resolve_start(const sim::World& world, const std::string& start_pose, int start) {
  if (!start_pose.empty()) {
    const auto v = parse_numbers(start_pose, 4, "--start-pose");
    check_coordinates({v[0], v[1], v[2]}, "--start-pose");
    return sim::StartPose{"custom", {v[0], v[1], v[2]}, v[3] * M_PI / 180.0};
  }
  if (world.starts.empty())
    throw std::invalid_argument("world " + world.name + " declares no start pose: give --start-pose x,y,z,yaw_deg");
  if (start < 0 || start >= static_cast<int>(world.starts.size()))
    throw std::invalid_argument("--start " + std::to_string(start) + ": world " + world.name + " has " +
                                std::to_string(world.starts.size()) + " start poses");
  return world.starts[static_cast<std::size_t>(start)];
}

void print_profile(const Globals& globals, const rt::Runtime& runtime) {
  if (!globals.profile) return;
  std::printf("\nprofile (%s)\n%s", runtime.describe().c_str(),
              const_cast<rt::Runtime&>(runtime).profiler().table().c_str());
}

}  // namespace gmmx::cli

int main(int argc, char** argv) {
  using namespace gmmx::cli;
  // The CPU fallback's ISA level is chosen here, once: a bad GMMX_ISA fails every command at once.
  try {
    gmmx::rt::build_info();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "gmmx: error: %s\n", e.what());
    return 1;
  }
  CLI::App app{"gmmx: communication-efficient 3D exploration with Gaussian mixture model maps"};
  app.require_subcommand(1);
  app.fallthrough();
  app.set_version_flag("--version", [] { return gmmx::rt::describe_build(); },
                       "print the version, source revision, build options, CPU features and OpenCL devices");
  Globals globals;
  app.add_option("--backend", globals.backend, "compute backend: auto, cpu or opencl (env GMMX_BACKEND)")
      ->check(CLI::IsMember({"auto", "cpu", "opencl"}, CLI::ignore_case));
  app.add_option("--device", globals.device, "OpenCL device index from `gmmx devices` (env GMMX_DEVICE)")
      ->check(CLI::Range(0, gmmx::rt::kMaxDevice));
  app.add_option("--threads", globals.threads,
                 "thread budget (default min(4, hardware threads); env GMMX_THREADS)")
      ->check(CLI::Range(1, gmmx::rt::kMaxThreads));
  app.add_flag("--require-opencl", globals.require_opencl,
               "fail instead of falling back to the CPU when the requested OpenCL backend is missing or fails "
               "(env GMMX_REQUIRE_OPENCL=1)");
  app.add_flag("--profile", globals.profile, "print a per-stage timing table at the end");
  app.add_flag("-q,--quiet", globals.quiet, "suppress warnings and progress output");

  std::function<int()> run;
  std::vector<std::pair<CLI::App*, std::function<int()>>> subs;
  for (auto& cmd : registry()) {
    CLI::App* sub = app.add_subcommand(cmd.name, cmd.description);
    subs.emplace_back(sub, cmd.setup(*sub, globals));
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    // "gmmx receive --help": help is handled before unexpected arguments, so an unknown command
    // would print the main help and exit 0.
    const auto extras = app.remaining();
    if (!extras.empty() && std::none_of(subs.begin(), subs.end(), [](const auto& s) { return s.first->parsed(); })) {
      std::fprintf(stderr, "gmmx: error: unknown command '%s' (see gmmx --help)\n", gmmx::io::printable(extras.front()).c_str());
      return 1;
    }
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    for (auto& [sub, fn] : subs)
      if (sub->parsed()) return fn();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "gmmx: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
