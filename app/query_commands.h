// Subcommand of the controller's query: query.
#pragma once

#include <CLI/CLI.hpp>

#include <cmath>
#include <string>

namespace fastcal::app {

struct QueryArgs {
  std::string db, batch, out, format = "csv", method = "improved";
  double azimuth_deg = NAN, zenith_deg = NAN, temperature_c = NAN;
  bool allow_released = true;
};
void AddQueryOptions(CLI::App* cmd, QueryArgs* a);
void RunQuery(const QueryArgs& a);

}  // namespace fastcal::app
