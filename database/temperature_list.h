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

// The one syntax of a temperature list on the command line (every command that takes
// one): FIRST:STEP:LAST (FIRST, FIRST + STEP, ..., LAST; mesh::TemperatureGridOptions:
// STEP > 0, LAST - FIRST a multiple of STEP) or a comma list ("-10,0,5.5"). Throws
// std::runtime_error naming `flag` and the text on a malformed one ("10:5", "a,b",
// "10:0:20"). The values are not checked against a model's range here
// (CheckTemperatureList does that).
std::vector<double> ParseTemperatureList(const std::string& flag, const std::string& text);

}  // namespace fastcal::database
