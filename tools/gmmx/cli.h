#pragma once
// The gmmx command line: each tools/gmmx/cmd_<name>.cpp registers one subcommand through a static
// Command object; main.cpp owns the global options (backend, device, threads, profile).

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "runtime/runtime.h"

namespace gmmx::cli {

/// Options every subcommand sees, filled by main.cpp before the subcommand runs.
struct Globals {
  std::string backend = "auto";
  int device = -1;
  int threads = 0;
  bool profile = false;
  bool quiet = false;

  /// Runtime options from the flags, with GMMX_BACKEND / GMMX_DEVICE / GMMX_THREADS filling what
  /// the flags left at their defaults.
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

/// Prints the runtime's per-stage profile table to stdout when --profile is given.
void print_profile(const Globals& globals, const rt::Runtime& runtime);

}  // namespace gmmx::cli
