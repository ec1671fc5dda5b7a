// Subcommand of the stroke service: serve (docs/service.md).
#pragma once

#include <CLI/CLI.hpp>

namespace fastcal::app {

void RegisterServeCommand(CLI::App* app);

}  // namespace fastcal::app
