// gmmx devices: what compute backends this machine offers and what `auto` would pick.
#include <cstdio>

#include "tools/gmmx/cli.h"

namespace gmmx::cli {
namespace {

const Command kDevices{"devices", "list OpenCL devices and the backend auto selects",
                       [](CLI::App&, const Globals& globals) -> std::function<int()> {
                         return [&globals] {
                           std::string error;
                           const auto devices = rt::list_opencl_devices(&error);
                           std::printf("cpu fallback: %d threads (budget)\n",
                                       rt::ThreadBudget(globals.threads).threads());
                           if (devices.empty()) std::printf("OpenCL: none (%s)\n", error.c_str());
                           for (const auto& d : devices)
                             std::printf("OpenCL device %d: %s [%s] type=%s units=%u mem=%.1f GiB fp64=%s %s\n",
                                         d.index, d.name.c_str(), d.platform.c_str(), d.type.c_str(),
                                         d.compute_units, static_cast<double>(d.global_mem_bytes) / (1 << 30),
                                         d.fp64 ? "yes" : "no", d.version.c_str());
                           auto opts = globals.runtime_options();
                           opts.quiet = true;
                           const rt::Runtime runtime(opts);
                           std::printf("selected (--backend %s): %s\n", globals.backend.c_str(),
                                       runtime.describe().c_str());
                           if (!runtime.fallback_reason().empty())
                             std::printf("  reason: %s\n", runtime.fallback_reason().c_str());
                           return 0;
                         };
                       }};

}  // namespace
}  // namespace gmmx::cli
