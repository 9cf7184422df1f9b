// dishmotion: the command-line front of the dishmotion library.

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "commands.hpp"
#include "dishmotion/version.hpp"
#include "output.hpp"

int main(int argc, char** argv) {
  using namespace dishmotion::cli;
  CLI::App app{
      fmt::format("dishmotion {}: positioning of the actuator-driven mechanisms of radio telescopes.\n"
                  "Units are in the flag names (mm, deg); exit codes: 0 success, 2 usage or bad input, "
                  "3 outside the limits or unreachable, 4 not converged.",
                  dishmotion::kVersion),
      "dishmotion"};
  app.set_version_flag("--version", fmt::format("dishmotion {}", dishmotion::kVersion));
  app.require_subcommand(1);
  Action action;
  add_summary_command(app, action);
  add_subreflector_commands(app, action);
  add_xy_commands(app, action);
  add_drives_commands(app, action);
  add_operations_commands(app, action);
  add_receivers_commands(app, action);
#ifdef DISHMOTION_WITH_SERVICE_CLIENT
  add_service_commands(app, action);
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kOk : kUsage;
  }
  if (!action) return kOk;
  return guarded(action);
}
