// gmmx config --dump COMMAND (explore, map or fit): the default config of a command as JSON, every key its --config reads.
#include <cstdio>
#include <memory>

#include "pipeline/config/config_fields.h"
#include "pipeline/config/config_file.h"
#include "tools/gmmx/cli.h"

namespace gmmx::cli {
namespace {

const Command kConfig{
    "config", "print the default config of explore, map or fit as JSON (the keys their --config FILE.json reads)",
    [](CLI::App& sub, const Globals&) -> std::function<int()> {
      auto which = std::make_shared<std::string>();
      sub.add_option("--dump", *which, "the command: explore, map or fit")
          ->check(CLI::IsMember({"explore", "map", "fit"}))
          ->required();
      return [which] {
        const std::string text = *which == "fit"   ? config::dump(config::FitConfig{})
                                 : *which == "map" ? config::dump(replay::MapRunConfig{})
                                                   : config::dump(explore::ExplorerConfig{});
        std::fputs(text.c_str(), stdout);
        return 0;
      };
    }};

}  // namespace
}  // namespace gmmx::cli
