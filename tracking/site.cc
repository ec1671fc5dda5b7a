#include "tracking/site.h"

#include <toml++/toml.h>

#include <cmath>
#include <map>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::tracking {

namespace {

constexpr double kDegToRad = M_PI / 180.0;

double Wrap360(double deg) {
  double a = std::fmod(deg, 360.0);
  if (a < 0) a += 360.0;
  return a >= 360.0 ? 0.0 : a;
}

// One { value, unit, source } parameter in SI (the model file's form).
double Parameter(const toml::table& root, const std::string& origin, const std::string& key, const std::map<std::string, double>& units,
                 double lo, double hi) {
  const auto node = root.at_path(key);
  const std::string hint = key.rfind("site.", 0) == 0
                               ? " (a database built before the [site] table: pass --model with a model file that has one)"
                               : " (a database built before the speed limits were in the model: pass --model)";
  if (!node) throw std::runtime_error(fmt::format("{}: {}: missing{}", origin, key, hint));
  const toml::table* t = node.as_table();
  if (!t) throw std::runtime_error(fmt::format("{}: {}: must be a table {{ value = ..., unit = ..., source = ... }}", origin, key));
  const auto v = (*t)["value"].value<double>();
  if (!v) throw std::runtime_error(fmt::format("{}: {}: value is missing or not a number", origin, key));
  const auto unit = (*t)["unit"].value<std::string>();
  std::string accepted;
  for (const auto& [u, f] : units) accepted += (accepted.empty() ? "\"" : ", \"") + u + "\"";
  if (!unit || !units.count(*unit))
    throw std::runtime_error(fmt::format("{}: {}: unit {} is not accepted here (one of {})", origin, key,
                                         unit ? "\"" + *unit + "\"" : std::string("missing"), accepted));
  const double si = *v * units.at(*unit);
  if (!std::isfinite(si) || si < lo || si > hi)
    throw std::runtime_error(fmt::format("{}: {}: value {} {} is out of range [{:g}, {:g}] (SI)", origin, key, *v, *unit, lo, hi));
  return si;
}

}  // namespace

bool SiteConfig::Check(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(std::abs(longitude_deg) <= 180)) return fail("longitude_deg must be in [-180, 180]");
  if (!(std::abs(latitude_deg) <= 90)) return fail("latitude_deg must be in [-90, 90]");
  if (!(height_m >= -1000 && height_m <= 10000)) return fail("height_m must be in [-1000, 10000]");
  if (!std::isfinite(x_axis_azimuth_deg)) return fail("x_axis_azimuth_deg must be finite");
  if (!(control_cycle_s > 0 && control_cycle_s <= 60)) return fail("control_cycle_s must be in (0, 60]");
  if (!(speed_tracking_max_m_s > 0 && std::isfinite(speed_tracking_max_m_s))) return fail("speed_tracking_max_m_s must be > 0");
  if (!(speed_slewing_max_m_s > 0 && std::isfinite(speed_slewing_max_m_s))) return fail("speed_slewing_max_m_s must be > 0");
  if (!(stroke_min_m < stroke_max_m)) return fail("stroke_min_m must be below stroke_max_m");
  return true;
}

double SiteConfig::ModelAzimuthDeg(double compass_azimuth_deg) const {
  return Wrap360(right_handed ? x_axis_azimuth_deg - compass_azimuth_deg : compass_azimuth_deg - x_axis_azimuth_deg);
}

double SiteConfig::CompassAzimuthDeg(double model_azimuth_deg) const {
  return Wrap360(right_handed ? x_axis_azimuth_deg - model_azimuth_deg : model_azimuth_deg + x_axis_azimuth_deg);
}

Eigen::Matrix3d SiteConfig::ModelFromEnu() const {
  const double ax = x_axis_azimuth_deg * kDegToRad;
  Eigen::Matrix3d m;
  m.row(0) << std::sin(ax), std::cos(ax), 0;  // +x in ENU
  if (right_handed)
    m.row(1) << -std::cos(ax), std::sin(ax), 0;
  else
    m.row(1) << std::cos(ax), -std::sin(ax), 0;
  m.row(2) << 0, 0, 1;
  return m;
}

SiteConfig SiteFromModelText(const std::string& text, const std::string& origin) {
  toml::table root;
  try {
    root = toml::parse(text, origin);
  } catch (const toml::parse_error& e) {
    throw std::runtime_error(fmt::format("{}: line {}: {}", origin, e.source().begin.line, e.description()));
  }
  const std::map<std::string, double> deg = {{"deg", 1.0}}, length = {{"m", 1.0}, {"mm", 1e-3}}, time = {{"s", 1.0}},
                                      speed = {{"m/s", 1.0}, {"mm/s", 1e-3}};
  SiteConfig s;
  s.longitude_deg = Parameter(root, origin, "site.longitude", deg, -180, 180);
  s.latitude_deg = Parameter(root, origin, "site.latitude", deg, -90, 90);
  s.height_m = Parameter(root, origin, "site.height", length, -1000, 10000);
  s.x_axis_azimuth_deg = Parameter(root, origin, "site.x_axis_azimuth", deg, -360, 360);
  const auto hand = root.at_path("site.handedness").value<std::string>();
  if (!hand || (*hand != "right" && *hand != "left"))
    throw std::runtime_error(fmt::format("{}: site.handedness: must be \"right\" or \"left\"", origin));
  s.right_handed = *hand == "right";
  s.control_cycle_s = Parameter(root, origin, "site.control_cycle", time, 0.01, 60);
  s.speed_tracking_max_m_s = Parameter(root, origin, "actuator.speed_tracking_max", speed, 1e-6, 1.0);
  s.speed_slewing_max_m_s = Parameter(root, origin, "actuator.speed_slewing_max", speed, 1e-6, 1.0);
  s.stroke_min_m = Parameter(root, origin, "actuator.stroke_min", length, -10, 0);
  s.stroke_max_m = Parameter(root, origin, "actuator.stroke_max", length, 0, 10);
  std::string why;
  if (!s.Check(&why)) throw std::runtime_error(fmt::format("{}: {}", origin, why));
  return s;
}

}  // namespace fastcal::tracking
