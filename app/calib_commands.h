// Subcommand of the virtual calibration: calibrate.
#pragma once

#include <CLI/CLI.hpp>

#include <string>

namespace fastcal::app {

struct CalibrateArgs {
  std::string model, out = "strokes.csv", report = "report.json", convention;
  double azimuth_deg = 0, zenith_deg = 0, temperature_c = 20;
  bool overwrite = false;         // --overwrite: replace an --out or --report that is not a calibration output
  bool fixed_ear_plates = false;  // --fixed-ear-plates: the ring-girder model "fixed" whatever the model file says
};
void AddCalibrateOptions(CLI::App* cmd, CalibrateArgs* a);
void RunCalibrate(const CalibrateArgs& a);

}  // namespace fastcal::app
