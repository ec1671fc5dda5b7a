// `fastcal diff OLD.h5 NEW.h5` (issue 16): what changed between two databases of the
// same layout and temperature list; a JSON summary, CSV maps and PNG maps.
#pragma once

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

namespace fastcal::app {

struct DiffArgs {
  std::string old_db, new_db, out_dir = "diff";
  std::vector<std::string> dbs;  // --db OLD --db NEW
  double temperature_c = 20;     // the net map's entry: this temperature, the apex of the largest change there
  bool no_plot = false;
  std::string python = "/usr/bin/python3", plot_script;
};
void AddDiffOptions(CLI::App* cmd, DiffArgs* a);
void RunDiff(const DiffArgs& a);

}  // namespace fastcal::app
