#include "database/temperature_list.h"

#include "mesh/temperature_grid.h"
#include "util/parse.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::database {

bool CheckTemperatureList(const std::vector<double>& t, double min_c, double max_c, std::string* why) {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (t.empty()) return fail("the temperature list is empty (need at least one temperature)");
  if (t.size() > static_cast<size_t>(kMaxTemperatures))
    return fail(fmt::format("the temperature list has {} values, more than the {} the spline takes", t.size(), kMaxTemperatures));
  for (size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i])) return fail(fmt::format("temperatures_c[{}] = {} is not finite", i, t[i]));
    if (t[i] < min_c || t[i] > max_c)
      return fail(
          fmt::format("temperatures_c[{}] = {} degC is outside the model's temperature range [{}, {}] degC", i, t[i], min_c, max_c));
    if (i > 0 && !(t[i] > t[i - 1]))
      return fail(
          fmt::format("temperatures_c[{}] = {} degC is not above temperatures_c[{}] = {} degC (the list must be "
                      "strictly increasing; uniform spacing is not required)",
                      i, t[i], i - 1, t[i - 1]));
  }
  return true;
}

std::vector<double> ParseTemperatureList(const std::string& flag, const std::string& text) {
  const auto colons = std::count(text.begin(), text.end(), ':');
  if (colons == 0) return util::ParseDoubleList(flag, text);
  if (colons != 2 || text.find(',') != std::string::npos)
    throw std::runtime_error(fmt::format("{} '{}': give FIRST:STEP:LAST or a comma list of temperatures [degC]", flag, text));
  const auto a = text.find(':'), b = text.rfind(':');
  mesh::TemperatureGridOptions o;
  o.first_c = util::ParseDouble(flag, text.substr(0, a), text);
  o.step_c = util::ParseDouble(flag, text.substr(a + 1, b - a - 1), text);
  o.last_c = util::ParseDouble(flag, text.substr(b + 1), text);
  std::string why;
  if (!o.Check(&why)) throw std::runtime_error(fmt::format("{} '{}': {}", flag, text, why));
  return mesh::MakeTemperatureGrid(o);
}

}  // namespace fastcal::database
