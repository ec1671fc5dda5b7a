#include "database/temperature_list.h"

#include <cmath>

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

}  // namespace fastcal::database
