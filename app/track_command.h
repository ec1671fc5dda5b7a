// Subcommands of tracking and slewing (docs/tracking.md): track, slew.
#pragma once

#include <CLI/CLI.hpp>

#include <cmath>
#include <string>

namespace fastcal::app {

struct TrackSourceArgs {
  double ra_deg = NAN, dec_deg = NAN, pm_ra = 0, pm_dec = 0, parallax_mas = 0;
  double azimuth_deg = NAN, zenith_deg = NAN;  // fixed (compass)
  std::string name;
};

struct TrackCommonArgs {
  std::string db, model, start, out, method = "improved";
  double dut1_s = 0, xp_arcsec = 0, yp_arcsec = 0, pressure_hpa = 0;
};

struct TrackArgs {
  TrackCommonArgs c;
  TrackSourceArgs src;
  std::string pointing_csv, pointing_frame = "compass", temperature_csv, strokes = "float64";
  double duration_s = NAN, step_s = NAN, temperature_c = NAN;
};

struct SlewArgs {
  TrackCommonArgs c;
  TrackSourceArgs from, to;
  std::string from_track;  // a fastcal track JSON: start from its last command
  std::string path = "paraboloid";
  double temperature_c = NAN, resolution_deg = 0.005;
};

// Exit codes (docs/tracking.md): 0 all within limits, 1 error, 2 a speed or stroke limit
// exceeded, 3 steps refused (thrown as CLI::RuntimeError with that code).
void AddTrackOptions(CLI::App* cmd, TrackArgs* a);
void RunTrack(const TrackArgs& a);
void AddSlewOptions(CLI::App* cmd, SlewArgs* a);
void RunSlew(const SlewArgs& a);

}  // namespace fastcal::app
