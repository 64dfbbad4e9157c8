#include "tools/gmmx/config_option.h"

namespace gmmx::cli {

ConfigFileOption::ConfigFileOption(CLI::App& sub) : sub_(sub) {
  sub.add_option("--config", file_,
                 "JSON file with any fields of this command's config (see --dump-config); options given on the "
                 "command line override it")
      ->check(CLI::ExistingFile);
  sub.add_option("--dump-config", dump_,
                 "write the effective config (defaults, then --config, then the options given) as JSON to FILE "
                 "(-: stdout) and exit");
}

void ConfigFileOption::reapply_given_options() const {
  for (CLI::Option* opt : sub_.get_options())
    if (opt->count() > 0 && opt->get_name() != "--config" && opt->get_name() != "--dump-config") opt->run_callback();
}

void ConfigFileOption::write(const std::string& text) const {
  if (dump_ == "-")
    std::fputs(text.c_str(), stdout);
  else
    io::write_file_bytes(dump_, text);
}

}  // namespace gmmx::cli
