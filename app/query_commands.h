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
  bool refuse_unsafe = false;  // --refuse-unsafe: a query using an entry that breaks a safety limit is refused
  bool overwrite = false;      // --overwrite: replace an existing --out that is not a query output
};
void AddQueryOptions(CLI::App* cmd, QueryArgs* a);
void RunQuery(const QueryArgs& a);

}  // namespace fastcal::app
