// Reading physical parameters from the model file. Each parameter is an inline
// table  name = { value = 700, unit = "mm^2", source = "assumed", note = "..." }
// whose unit must be one that the parameter's dimension accepts; the value is
// converted to SI. Every error names the file and the key (e.g. main_cable.area).
#pragma once

#include <toml++/toml.h>

#include <set>
#include <string>
#include <vector>

namespace fastcal::models {

enum class Dimension {
  kLength,
  kArea,
  kStress,
  kForce,
  kStiffness,
  kMassPerArea,
  kMass,
  kDensity,
  kPerKelvin,
  kTemperature,
  kAcceleration,
  kSecondMoment,
  kDimensionless,
  kAngle,
  kSpeed,
  kTime
};

struct ParameterRecord {
  std::string key;  // dotted key
  double value_si = 0;
  double value = 0;    // as written
  std::string unit;    // as written
  std::string source;  // "published" or "assumed"
  std::string note;
};

class ParameterReader {
 public:
  ParameterReader(const toml::table& root, std::string file) : root_(root), file_(std::move(file)) {}
  // Reads a required parameter; checks value in [min_si, max_si] (SI) and the unit.
  double Get(const std::string& dotted_key, Dimension dim, double min_si, double max_si);
  std::string GetString(const std::string& dotted_key, const std::vector<std::string>& allowed);
  std::string GetPath(const std::string& dotted_key);
  bool GetBool(const std::string& dotted_key);
  long GetInt(const std::string& dotted_key, long min, long max);
  // Marks a key as known without reading it (a key read by other code, or provenance).
  void Accept(const std::string& dotted_key) { known_.insert(dotted_key); }
  // Marks every key under the table `dotted_table` (e.g. "update.surveys") as known.
  void AcceptTree(const std::string& dotted_table) { known_trees_.insert(dotted_table); }
  // After every Get*: throws std::runtime_error for the first key of the file that no
  // Get* read and no Accept* named (a misspelt key would otherwise be silently default),
  // naming the file, the key, its table and the nearest known key of the file ("did you
  // mean ..."). A parameter table { value, unit, source, note } may hold only those four.
  void CheckNoUnknownKeys() const;
  const std::vector<ParameterRecord>& records() const { return records_; }
  const std::string& file() const { return file_; }

 private:
  toml::node_view<const toml::node> Find(const std::string& dotted_key);  // also marks the key known
  [[noreturn]] void Fail(const std::string& key, const std::string& what) const;
  const toml::table& root_;
  std::string file_;
  std::vector<ParameterRecord> records_;
  std::set<std::string> known_;        // dotted keys read or accepted
  std::set<std::string> known_trees_;  // dotted tables accepted whole
};

// The number of single-character insertions, deletions and substitutions that turn a
// into b (Levenshtein distance); used to suggest the nearest known key.
size_t EditDistance(const std::string& a, const std::string& b);

}  // namespace fastcal::models
