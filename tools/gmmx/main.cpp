// gmmx: communication-efficient exploration with Gaussian mixture model maps.
#include <cstdio>
#include <exception>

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
  o.quiet = quiet;
  return o;
}

void print_profile(const Globals& globals, const rt::Runtime& runtime) {
  if (!globals.profile) return;
  std::printf("\nprofile (%s)\n%s", runtime.describe().c_str(),
              const_cast<rt::Runtime&>(runtime).profiler().table().c_str());
}

}  // namespace gmmx::cli

int main(int argc, char** argv) {
  using namespace gmmx::cli;
  CLI::App app{"gmmx: communication-efficient 3D exploration with Gaussian mixture model maps"};
  app.require_subcommand(1);
  app.fallthrough();
  Globals globals;
  app.add_option("--backend", globals.backend, "compute backend: auto, cpu or opencl (env GMMX_BACKEND)")
      ->check(CLI::IsMember({"auto", "cpu", "opencl"}, CLI::ignore_case));
  app.add_option("--device", globals.device, "OpenCL device index from `gmmx devices` (env GMMX_DEVICE)")
      ->check(CLI::Range(0, 1024));
  app.add_option("--threads", globals.threads,
                 "thread budget (default min(4, hardware threads); env GMMX_THREADS)")
      ->check(CLI::Range(1, 1024));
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
