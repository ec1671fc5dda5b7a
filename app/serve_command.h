// Subcommand of the stroke service: serve (docs/service.md).
#pragma once

#include "service/server.h"

#include <CLI/CLI.hpp>

#include <string>

namespace fastcal::app {

struct ServeArgs {
  service::ServerOptions options;
  std::string log_level = "info";
};

void AddServeOptions(CLI::App* cmd, ServeArgs* a);
// Serves until SIGTERM/SIGINT (SIGHUP reloads); throws on bad options.
void RunServe(const ServeArgs& a);

}  // namespace fastcal::app
