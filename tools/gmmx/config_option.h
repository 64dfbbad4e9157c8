#pragma once
// --config FILE.json and --dump-config FILE for a subcommand whose settings form one config struct
// (pipeline/config/config_fields.h). The effective config is the struct's defaults, overwritten by
// the file, overwritten by the options given on the command line.
//
// Use: in the setup, `auto cfg = std::make_shared<ConfigFileOption>(sub);` after declaring the
// subcommand's options; in the run function, `cfg->load(config)` (re-applies the given options that
// are bound to config's fields), then apply the options that are not bound directly, each only if
// cfg->given("--name"); then `if (cfg->dump(config)) return 0;`.
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "pipeline/config/config_file.h"
#include "pipeline/io/point_cloud_io.h"

namespace gmmx::cli {

class ConfigFileOption {
 public:
  explicit ConfigFileOption(CLI::App& sub);

  /// Whether option `name` ("--mode") was given on the command line.
  bool given(const std::string& name) const { return sub_.count(name) > 0; }

  /// With --config: config = defaults overwritten by the file, then every option given on the
  /// command line is applied again (its CLI11 callback re-stores the parsed value). Without: no-op.
  template <class T>
  void load(T& config) const {
    if (file_.empty()) return;
    T merged{};
    config::load_file(file_, merged);
    config = merged;
    reapply_given_options();
  }

  /// With --dump-config: checks config (its validate(""), the run's own check, so what is written
  /// runs) and writes it as JSON to the file ("-": stdout); returns true.
  template <class T>
  bool dump(const T& config) const {
    if (dump_.empty()) return false;
    if constexpr (requires { config.validate(std::string()); }) config.validate("");
    write(config::dump(config));
    return true;
  }

 private:
  void reapply_given_options() const;
  void write(const std::string& text) const;

  CLI::App& sub_;
  std::string file_;
  std::string dump_;
};

}  // namespace gmmx::cli
