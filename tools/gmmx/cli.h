#pragma once
// The gmmx command line: each tools/gmmx/cmd_<name>.cpp registers one subcommand through a static
// Command object; main.cpp owns the global options (backend, device, threads, profile).

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "pipeline/keyframe.h"
#include "pipeline/sim/world.h"
#include "pipeline/types.h"
#include "runtime/runtime.h"

namespace gmmx::cli {

/// Options every subcommand sees, filled by main.cpp before the subcommand runs.
struct Globals {
  std::string backend = "auto";
  int device = -1;
  int threads = 0;
  bool profile = false;
  bool quiet = false;
  bool require_opencl = false;  ///< --require-opencl: no CPU fallback from a requested OpenCL backend

  /// Runtime options from the flags, with GMMX_BACKEND / GMMX_DEVICE / GMMX_THREADS /
  /// GMMX_REQUIRE_OPENCL filling what the flags left at their defaults.
  rt::RuntimeOptions runtime_options() const;
};

/// A subcommand: setup() declares its options on `sub` and returns the function run after parsing
/// (its return value is the exit status).
struct Command {
  using Setup = std::function<std::function<int()>(CLI::App& sub, const Globals& globals)>;
  Command(std::string name, std::string description, Setup setup);
};

struct Registered {
  std::string name;
  std::string description;
  Command::Setup setup;
};
std::vector<Registered>& registry();

/// Validators for numeric options whose messages quote the value and the bound briefly (CLI11's
/// PositiveNumber and NonNegativeNumber print DBL_MAX with 300 digits).
CLI::Validator positive_number();
CLI::Validator non_negative_number();

/// Parses `count` comma-separated finite numbers for option `option` ("--pose"); throws
/// std::invalid_argument naming the option and the bad item.
std::vector<double> parse_numbers(const std::string& text, std::size_t count, const std::string& option);

/// Throws std::invalid_argument naming `option` unless every value is a coordinate within the input
/// limit max_coordinate_m (pipeline/io/input_limits.h: farther out float32 ray tracing breaks).
void check_coordinates(const std::vector<double>& values, const std::string& option);

/// Parses "xmin,ymin,zmin,xmax,ymax,zmax" for --box: six coordinates within the input limit, every
/// max above its min; throws std::invalid_argument naming --box.
Box parse_box(const std::string& text);

/// The start of a run: --start-pose "x,y,z,yaw_deg" when given (coordinates within the input
/// limit), else the world's start pose number `start`; throws std::invalid_argument naming the option.
sim::StartPose resolve_start(const sim::World& world, const std::string& start_pose, int start);

/// map_cloud.ply at `path`: `points` samples of the keyframes' occupied GMMs (each keyframe's own
/// stream, pipeline/map/gmm_sampling.h); nothing is written for 0 points or no occupied component.
void write_map_cloud(rt::Runtime& runtime, const std::vector<Keyframe>& keyframes, std::size_t points,
                     std::uint64_t seed, const std::string& path);

/// Prints the runtime's per-stage profile table to stdout when --profile is given.
void print_profile(const Globals& globals, const rt::Runtime& runtime);

}  // namespace gmmx::cli
