// Subcommands of the simulated as-built telescope (issue 7, docs/digital-twin.md):
// twin, site-calibrate, twin-study.
#pragma once

#include <CLI/CLI.hpp>

namespace fastcal::app {

void RegisterTwinCommands(CLI::App* app);

}  // namespace fastcal::app
