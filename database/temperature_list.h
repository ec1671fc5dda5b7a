// The one rule for the temperature list of a database (the knots of the natural cubic
// spline in temperature, interp/temperature_spline.h). The database build
// (calib::RunBuild) enforces it.
#pragma once

#include <string>
#include <vector>

namespace fastcal::database {

// The largest number of temperatures (the spline's NaturalCubicSpline::kMaxKnots).
constexpr int kMaxTemperatures = 2000;

// True if `temperatures_c` [degC] is a valid temperature list for a model whose declared
// range is [min_c, max_c]: 1 to kMaxTemperatures values, all finite, strictly increasing
// and within [min_c, max_c]. Uniform spacing is NOT required: the natural cubic spline
// takes any strictly increasing knots (a list of one temperature gives a table that is
// queried at that temperature only). Otherwise false, and *why (if not null) names the
// first offending index and value, e.g. "temperatures_c[2] = 15 degC is not above
// temperatures_c[1] = 15 degC (the list must be strictly increasing)".
bool CheckTemperatureList(const std::vector<double>& temperatures_c, double min_c, double max_c, std::string* why);

}  // namespace fastcal::database
