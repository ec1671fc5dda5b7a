// fastcal: the open-loop control database of FAST's active reflector.
// A table of subcommands; each parses and validates its options, calls a testable
// library function and writes its outputs atomically.
#include "app/build_commands.h"
#include "app/calib_commands.h"
#include "app/common.h"
#include "app/error_study_commands.h"
#include "app/model_commands.h"
#include "app/query_commands.h"
#include "app/track_command.h"
#include "app/twin_commands.h"

#include <CLI/CLI.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <exception>

int main(int argc, char** argv) {
  auto logger = spdlog::stderr_color_mt("fastcal");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("[%H:%M:%S.%e] %v");
  CLI::App app{"fastcal " + fastcal::app::SoftwareVersion() +
               ": FE virtual calibration and open-loop control database of FAST's active reflector.\n"
               "Units: lengths and strokes in m, angles in degrees, temperatures in degC, forces in N."};
  app.require_subcommand(1);
  app.set_version_flag("--version", fastcal::app::SoftwareVersion());
  bool quiet = false;
  app.add_flag("-q,--quiet", quiet, "Only warnings and errors on the terminal");
  app.parse_complete_callback([&] { if (quiet) spdlog::set_level(spdlog::level::warn); });
  fastcal::app::RegisterModelCommands(&app);
  fastcal::app::RegisterCalibCommands(&app);
  fastcal::app::RegisterBuildCommands(&app);
  fastcal::app::RegisterQueryCommands(&app);
  fastcal::app::RegisterTrackCommand(&app);
  fastcal::app::RegisterErrorStudyCommands(&app);
  fastcal::app::RegisterTwinCommands(&app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fastcal: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
