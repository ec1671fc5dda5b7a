#include "mesh/temperature_grid.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace fastcal::mesh {

bool TemperatureGridOptions::Check(std::string* why) const {
  std::ostringstream m;
  if (!std::isfinite(first_c) || !std::isfinite(last_c) || !std::isfinite(step_c)) {
    m << "temperatures must be finite, got first_c = " << first_c << ", last_c = " << last_c << ", step_c = " << step_c;
  } else if (!(step_c > 0.0)) {
    m << "step_c must be > 0, got " << step_c;
  } else if (!(last_c > first_c)) {
    m << "last_c must be > first_c, got first_c = " << first_c << ", last_c = " << last_c;
  } else {
    const double n = (last_c - first_c) / step_c;
    if (std::abs(n - std::round(n)) > 1e-9 * std::max(1.0, n)) {
      m << "(last_c - first_c) / step_c must be an integer, got " << n;
    } else if (n > 10000) {
      m << "too many temperatures: " << n + 1;
    } else {
      return true;
    }
  }
  if (why) *why = m.str();
  return false;
}

std::vector<double> MakeTemperatureGrid(const TemperatureGridOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("TemperatureGridOptions: " + why);
  const long n = std::lround((options.last_c - options.first_c) / options.step_c);
  std::vector<double> t;
  for (long i = 0; i < n; ++i) t.push_back(options.first_c + i * options.step_c);
  t.push_back(options.last_c);
  return t;
}

bool ValidateTemperatureGrid(const std::vector<double>& t, std::string* why, double relative_tolerance) {
  std::ostringstream m;
  m.precision(17);
  bool ok = true;
  if (t.size() < 2) {
    m << "need at least 2 temperatures, got " << t.size();
    ok = false;
  }
  for (std::size_t i = 0; ok && i < t.size(); ++i) {
    if (!std::isfinite(t[i])) {
      m << "temperature [" << i << "] is not finite: " << t[i];
      ok = false;
    }
  }
  for (std::size_t i = 1; ok && i < t.size(); ++i) {
    if (!(t[i] > t[i - 1])) {
      m << "temperatures must be strictly increasing: [" << i - 1 << "] = " << t[i - 1] << " C, [" << i << "] = " << t[i] << " C";
      ok = false;
    }
  }
  if (ok) {
    const double step = t[1] - t[0];
    for (std::size_t i = 2; ok && i < t.size(); ++i) {
      const double d = t[i] - t[i - 1];
      if (std::abs(d - step) > relative_tolerance * step) {
        m << "temperatures must be uniformly spaced: step [" << i - 1 << "->" << i << "] = " << d << " C differs from the first step "
          << step << " C";
        ok = false;
      }
    }
  }
  if (!ok && why) *why = m.str();
  return ok;
}

}  // namespace fastcal::mesh
