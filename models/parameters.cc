#include "models/parameters.h"

#include <cmath>
#include <map>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::models {

namespace {

// Accepted units per dimension and their factor to SI (temperature: offset-free, degC is the base).
const std::map<Dimension, std::map<std::string, double>>& Units() {
  static const std::map<Dimension, std::map<std::string, double>> u = {
      {Dimension::kLength, {{"m", 1.0}, {"mm", 1e-3}}},
      {Dimension::kArea, {{"m^2", 1.0}, {"mm^2", 1e-6}}},
      {Dimension::kStress, {{"Pa", 1.0}, {"MPa", 1e6}, {"GPa", 1e9}}},
      {Dimension::kForce, {{"N", 1.0}, {"kN", 1e3}}},
      {Dimension::kStiffness, {{"N/m", 1.0}, {"kN/m", 1e3}, {"MN/m", 1e6}}},
      {Dimension::kMassPerArea, {{"kg/m^2", 1.0}}},
      {Dimension::kMass, {{"kg", 1.0}}},
      {Dimension::kDensity, {{"kg/m^3", 1.0}}},
      {Dimension::kPerKelvin, {{"1/K", 1.0}}},
      {Dimension::kTemperature, {{"degC", 1.0}}},
      {Dimension::kAcceleration, {{"m/s^2", 1.0}}},
      {Dimension::kSecondMoment, {{"m^4", 1.0}}},
      {Dimension::kDimensionless, {{"1", 1.0}}},
      {Dimension::kAngle, {{"deg", 1.0}}},
      {Dimension::kSpeed, {{"m/s", 1.0}, {"mm/s", 1e-3}}},
      {Dimension::kTime, {{"s", 1.0}}},
  };
  return u;
}

std::string UnitList(Dimension d) {
  std::string s;
  for (const auto& [name, f] : Units().at(d)) s += (s.empty() ? "" : ", ") + ("\"" + name + "\"");
  return s;
}

}  // namespace

toml::node_view<const toml::node> ParameterReader::Find(const std::string& key) const { return root_.at_path(key); }

void ParameterReader::Fail(const std::string& key, const std::string& what) const {
  throw std::runtime_error(fmt::format("{}: {}: {}", file_, key, what));
}

double ParameterReader::Get(const std::string& key, Dimension dim, double min_si, double max_si) {
  const auto node = Find(key);
  if (!node) Fail(key, "missing (expected { value = ..., unit = ..., source = \"published\"|\"assumed\" })");
  const toml::table* t = node.as_table();
  if (!t) Fail(key, "must be a table { value = ..., unit = ..., source = ... }");
  const auto v = (*t)["value"];
  double value;
  if (auto d = v.value<double>())
    value = *d;
  else
    Fail(key, "value is missing or not a number");
  const auto unit = (*t)["unit"].value<std::string>();
  if (!unit) Fail(key, fmt::format("unit is missing (one of {})", UnitList(dim)));
  const auto& table = Units().at(dim);
  const auto it = table.find(*unit);
  if (it == table.end()) Fail(key, fmt::format("unit \"{}\" is not accepted here (one of {})", *unit, UnitList(dim)));
  const auto source = (*t)["source"].value<std::string>();
  if (!source || (*source != "published" && *source != "assumed")) Fail(key, "source must be \"published\" or \"assumed\"");
  const double si = value * it->second;
  if (!std::isfinite(si)) Fail(key, fmt::format("value {} is not finite", value));
  if (si < min_si || si > max_si) Fail(key, fmt::format("value {} {} is out of range [{:g}, {:g}] (SI)", value, *unit, min_si, max_si));
  records_.push_back({key, si, value, *unit, *source, (*t)["note"].value_or(std::string())});
  return si;
}

std::string ParameterReader::GetString(const std::string& key, const std::vector<std::string>& allowed) {
  const auto v = Find(key).value<std::string>();
  if (!v) Fail(key, "missing or not a string");
  if (!allowed.empty()) {
    bool ok = false;
    std::string list;
    for (const auto& a : allowed) {
      ok |= (*v == a);
      list += (list.empty() ? "" : ", ") + ("\"" + a + "\"");
    }
    if (!ok) Fail(key, fmt::format("\"{}\" is not one of {}", *v, list));
  }
  return *v;
}

std::string ParameterReader::GetPath(const std::string& key) { return GetString(key, {}); }

bool ParameterReader::GetBool(const std::string& key) {
  const auto v = Find(key).value<bool>();
  if (!v) Fail(key, "missing or not true/false");
  return *v;
}

long ParameterReader::GetInt(const std::string& key, long min, long max) {
  const auto v = Find(key).value<int64_t>();
  if (!v) Fail(key, "missing or not an integer");
  if (*v < min || *v > max) Fail(key, fmt::format("{} is out of range [{}, {}]", *v, min, max));
  return static_cast<long>(*v);
}

}  // namespace fastcal::models
