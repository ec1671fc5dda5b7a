// The discrete temperatures of the calibration database (paper §3.4,
// docs/conventions.md §11): uniform ambient temperatures in °C.
#pragma once

#include <string>
#include <vector>

namespace fastcal::mesh {

struct TemperatureGridOptions {
  double first_c = -10.0;  // lowest discrete temperature, °C
  double last_c = 40.0;    // highest discrete temperature, °C (inclusive)
  double step_c = 5.0;     // spacing, °C; (last − first) must be a multiple

  // False (and why, naming the field and its value) unless values are
  // finite, step > 0, last > first and (last − first)/step is an integer
  // within 1e-9 and at most 10000.
  bool Check(std::string* why) const;
};

// The temperatures first, first + step, …, last (default −10 … 40 °C in
// 5 °C steps: 11 values). Each value is first + i·step (no accumulation of
// rounding); the last is exactly `last_c`. Throws std::invalid_argument
// naming the bad value if options.Check fails.
std::vector<double> MakeTemperatureGrid(const TemperatureGridOptions& options = TemperatureGridOptions());

// True if `temperatures_c` (°C) is a uniform grid such as MakeTemperatureGrid
// makes: at least 2 values, all finite, strictly increasing and uniformly
// spaced (every step within `relative_tolerance` of the first step).
// Otherwise false and `why` (if not null) names the first offending index and
// value. This is NOT the rule for a database's temperature list, which need
// not be uniform: see database::CheckTemperatureList
// (database/temperature_list.h).
bool ValidateTemperatureGrid(const std::vector<double>& temperatures_c, std::string* why, double relative_tolerance = 1e-9);

}  // namespace fastcal::mesh
