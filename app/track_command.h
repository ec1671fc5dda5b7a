// Subcommands of tracking and slewing (docs/tracking.md): track, slew.
#pragma once

#include <CLI/CLI.hpp>

namespace fastcal::app {

void RegisterTrackCommand(CLI::App* app);

}  // namespace fastcal::app
