#include "service/safety_limits.h"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <cmath>
#include <optional>
#include <stdexcept>

namespace fastcal::service {

bool LimitDefaults::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!std::isfinite(stroke_min_m) || !std::isfinite(stroke_max_m) || !(stroke_min_m < stroke_max_m))
    return fail(fmt::format("stroke_min_m ({}) must be finite and below stroke_max_m ({})", stroke_min_m, stroke_max_m));
  if (!std::isfinite(speed_tracking_max_m_per_s) || !(speed_tracking_max_m_per_s > 0))
    return fail(fmt::format("speed_tracking_max_m_per_s ({}) must be a positive finite speed", speed_tracking_max_m_per_s));
  if (!std::isfinite(speed_slewing_max_m_per_s) || !(speed_slewing_max_m_per_s >= speed_tracking_max_m_per_s))
    return fail(fmt::format("speed_slewing_max_m_per_s ({}) must be finite and >= speed_tracking_max_m_per_s ({})",
                            speed_slewing_max_m_per_s, speed_tracking_max_m_per_s));
  return true;
}

namespace {

struct Unit {
  const char* name;
  double to_si;
};

// The value of actuator.<key> in SI units, or nullopt if absent.
std::optional<double> ReadValue(const toml::table& root, const std::string& key, std::initializer_list<Unit> units) {
  const toml::node_view<const toml::node> node = root["actuator"][key];
  if (!node) return std::nullopt;
  const std::string where = "the database's model text, [actuator] " + key;
  double value = NAN, scale = 1;
  if (const auto* t = node.as_table()) {
    const auto v = (*t)["value"].value<double>();
    if (!v) throw std::runtime_error(where + ": 'value' is missing or not a number");
    value = *v;
    const auto u = (*t)["unit"].value<std::string>();
    if (!u) throw std::runtime_error(where + ": 'unit' is missing or not a string");
    bool known = false;
    std::string names;
    for (const Unit& unit : units) {
      names += (names.empty() ? "" : ", ") + std::string(unit.name);
      if (*u == unit.name) scale = unit.to_si, known = true;
    }
    if (!known) throw std::runtime_error(fmt::format("{}: unit '{}' is not one of {}", where, *u, names));
  } else if (const auto v = node.value<double>()) {
    value = *v;
  } else {
    throw std::runtime_error(where + ": not a number or a { value, unit } table");
  }
  if (!std::isfinite(value)) throw std::runtime_error(fmt::format("{}: value {} is not finite", where, value));
  return value * scale;
}

}  // namespace

SafetyLimits ResolveLimits(const std::string& model_text, const LimitDefaults& defaults) {
  std::string why;
  if (!defaults.Check(&why)) throw std::invalid_argument("service limits: " + why);
  SafetyLimits s;
  s.stroke_min_m = defaults.stroke_min_m, s.stroke_max_m = defaults.stroke_max_m;
  s.speed_tracking_max_m_per_s = defaults.speed_tracking_max_m_per_s;
  s.speed_slewing_max_m_per_s = defaults.speed_slewing_max_m_per_s;
  s.stroke_source = s.speed_source = "options";
  if (model_text.empty()) return s;
  toml::table root;
  try {
    root = toml::parse(std::string_view(model_text), std::string_view("model text"));
  } catch (const toml::parse_error& e) {
    throw std::runtime_error(fmt::format("the database's model text is not TOML: {} (line {})", e.description(), e.source().begin.line));
  }
  const auto lo = ReadValue(root, "stroke_min", {{"m", 1.0}, {"cm", 0.01}, {"mm", 0.001}});
  const auto hi = ReadValue(root, "stroke_max", {{"m", 1.0}, {"cm", 0.01}, {"mm", 0.001}});
  if (lo.has_value() != hi.has_value())
    throw std::runtime_error("the database's model text has only one of [actuator] stroke_min and stroke_max");
  if (lo) s.stroke_min_m = *lo, s.stroke_max_m = *hi, s.stroke_source = "model";
  const auto tr = ReadValue(root, "speed_tracking_max", {{"m/s", 1.0}, {"mm/s", 0.001}});
  const auto sl = ReadValue(root, "speed_slewing_max", {{"m/s", 1.0}, {"mm/s", 0.001}});
  if (tr.has_value() != sl.has_value())
    throw std::runtime_error("the database's model text has only one of [actuator] speed_tracking_max and speed_slewing_max");
  if (tr) s.speed_tracking_max_m_per_s = *tr, s.speed_slewing_max_m_per_s = *sl, s.speed_source = "model";
  LimitDefaults check{s.stroke_min_m, s.stroke_max_m, s.speed_tracking_max_m_per_s, s.speed_slewing_max_m_per_s};
  if (!check.Check(&why)) throw std::runtime_error("the database's model text: [actuator] limits: " + why);
  return s;
}

}  // namespace fastcal::service
