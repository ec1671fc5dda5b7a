#include "models/parameters.h"

#include <algorithm>
#include <cmath>
#include <functional>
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

toml::node_view<const toml::node> ParameterReader::Find(const std::string& key) {
  known_.insert(key);
  return root_.at_path(key);
}

size_t EditDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

void ParameterReader::CheckNoUnknownKeys() const {
  // Every table that holds a known key is itself known.
  std::set<std::string> tables;
  for (const std::string& k : known_)
    for (size_t dot = k.find('.'); dot != std::string::npos; dot = k.find('.', dot + 1)) tables.insert(k.substr(0, dot));
  auto nearest = [&](const std::string& name, const std::string& table) {
    std::string best;
    size_t best_d = std::string::npos;
    for (const std::string& k : known_) {
      const size_t dot = k.rfind('.');
      const std::string t = dot == std::string::npos ? "" : k.substr(0, dot), leaf = k.substr(dot + 1);
      // Prefer the keys of the same table: another table's key costs its table's distance too.
      const size_t d = EditDistance(name, leaf) + (t == table ? 0 : EditDistance(table, t) + 1);
      if (d < best_d) best_d = d, best = k;
    }
    for (const std::string& t : tables) {
      const size_t d = EditDistance(table.empty() ? name : table + "." + name, t);
      if (d < best_d) best_d = d, best = "[" + t + "]";
    }
    return best.empty() ? std::string() : fmt::format(" (did you mean {}?)", best);
  };
  std::function<void(const toml::table&, const std::string&)> walk = [&](const toml::table& t, const std::string& prefix) {
    for (const auto& [key_node, node] : t) {
      const std::string key(key_node.str());
      const std::string path = prefix.empty() ? key : prefix + "." + key;
      if (known_trees_.count(path)) continue;
      const std::string where = prefix.empty() ? "at the top level" : fmt::format("in table [{}]", prefix);
      if (known_.count(path)) {
        // A parameter { value, unit, source, note }: nothing else inside.
        if (const toml::table* p = node.as_table(); p && p->contains("value"))
          for (const auto& [sub, v] : *p) {
            const std::string s(sub.str());
            if (s != "value" && s != "unit" && s != "source" && s != "note") {
              std::string best;
              size_t best_d = std::string::npos;
              for (const char* f : {"value", "unit", "source", "note"})
                if (const size_t d = EditDistance(s, f); d < best_d) best_d = d, best = f;
              throw std::runtime_error(
                  fmt::format("{}: {}: unknown field '{}' in the parameter {} (a parameter holds value, unit, "
                              "source and note; did you mean {}?)",
                              file_, path, s, path, best));
            }
          }
        continue;
      }
      if (const toml::table* sub = node.as_table(); sub && tables.count(path)) {
        walk(*sub, path);
        continue;
      }
      throw std::runtime_error(
          fmt::format("{}: unknown {} '{}' {}{}", file_, node.is_table() ? "table" : "key", path, where, nearest(key, prefix)));
    }
  };
  walk(root_, "");
}

void ParameterReader::Fail(const std::string& key, const std::string& what) const {
  // A missing key next to an unknown one of a similar name: most likely a misspelling.
  std::string hint;
  const size_t dot = key.rfind('.');
  const std::string leaf = key.substr(dot == std::string::npos ? 0 : dot + 1);
  const toml::table* table = dot == std::string::npos ? &root_ : root_.at_path(key.substr(0, dot)).as_table();
  if (table && !table->contains(leaf))
    for (const auto& [k, v] : *table) {
      const std::string s(k.str());
      const std::string path = dot == std::string::npos ? s : key.substr(0, dot) + "." + s;
      if (!known_.count(path) && EditDistance(s, leaf) <= std::max<size_t>(2, leaf.size() / 3)) {
        hint = fmt::format(" (the file has the unknown key '{}': misspelt?)", path);
        break;
      }
    }
  throw std::runtime_error(fmt::format("{}: {}: {}{}", file_, key, what, hint));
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
