#include "database/merge.h"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::database {

namespace fs = std::filesystem;

namespace {

// "k/N" -> N (0 if not of that form).
int ShardCount(const std::string& shard) {
  const auto slash = shard.find('/');
  if (slash == std::string::npos) return 0;
  try {
    return std::stoi(shard.substr(slash + 1));
  } catch (const std::exception&) {
    return 0;
  }
}

// The first differing "key": value of two option texts ({"key": "value", ...}), as
// "key (a: x, b: y)".
std::string OptionDifference(const std::string& a, const std::string& b) {
  size_t i = 0;
  while (i < a.size() && i < b.size() && a[i] == b[i]) ++i;
  const size_t key_end = a.rfind("\": ", i), key_begin = key_end == std::string::npos ? std::string::npos : a.rfind('"', key_end - 1);
  const std::string key = key_begin == std::string::npos ? "build_options" : a.substr(key_begin + 1, key_end - key_begin - 1);
  auto around = [i](const std::string& s) { return s.substr(i, 40); };
  return fmt::format("build option '{}' (first difference: '{}' vs '{}')", key, around(a), around(b));
}

}  // namespace

std::vector<std::string> MergeDatabases(const std::vector<std::string>& inputs, const std::string& out_path, bool overwrite,
                                        const WriteOptions& write, bool allow_incomplete) {
  if (inputs.empty()) throw std::invalid_argument("merge: no input databases");
  if (std::string why; !write.Check(&why)) throw std::invalid_argument("merge: WriteOptions: " + why);
  if (fs::is_directory(out_path)) throw std::runtime_error(fmt::format("--out {} is a directory: give a database file name", out_path));
  for (const std::string& in : inputs)
    if (std::error_code ec; fs::exists(out_path) && fs::equivalent(in, out_path, ec))
      throw std::runtime_error(fmt::format("--out {} is one of the inputs: refusing to write over it", out_path));
  if (fs::exists(out_path) && !overwrite) throw std::runtime_error(fmt::format("{}: exists; use --overwrite to replace it", out_path));
  Database first = ReadDatabase(inputs[0]);
  const int nt = first.num_temperatures, np = first.num_points, na = first.num_actuators;
  std::vector<EntryRecord> entries(static_cast<size_t>(nt) * np);
  std::vector<bool> have(entries.size(), false);
  std::vector<std::string> shards_seen;
  auto shard_free = [](const std::string& opts) {
    const auto at = opts.find("\"shard\"");
    return at == std::string::npos ? opts : opts.substr(0, at);
  };
  for (size_t k = 0; k < inputs.size(); ++k) {
    Database db = k == 0 ? std::move(first) : ReadDatabase(inputs[k]);
    if (k == 0) first.header = db.header;
    const DatabaseHeader& h = db.header;
    std::string differs;
    if (h.model_sha256 != first.header.model_sha256)
      differs = fmt::format("model_sha256 ({} vs {})", h.model_sha256, first.header.model_sha256);
    else if (h.layout_sha256 != first.header.layout_sha256)
      differs = fmt::format("layout_sha256, the layout or the temperature list ({} vs {})", h.layout_sha256, first.header.layout_sha256);
    else if (db.num_actuators != na)
      differs = fmt::format("the number of actuators ({} vs {})", db.num_actuators, na);
    else if (shard_free(h.build_options_json) != shard_free(first.header.build_options_json))
      differs = OptionDifference(shard_free(h.build_options_json), shard_free(first.header.build_options_json));
    else if (ShardCount(h.shard) != ShardCount(first.header.shard))
      differs = fmt::format("the shard count (shard {} vs {}: shards of two different splits)", h.shard, first.header.shard);
    if (!differs.empty())
      throw std::runtime_error(
          fmt::format("{}: comes from another build than {}: differing {}; not merged", inputs[k], inputs[0], differs));
    shards_seen.push_back(h.shard);
    for (size_t idx = 0; idx < db.status.size(); ++idx) {
      if (db.status[idx] == EntryStatus::kPending) continue;
      EntryRecord e = db.reports[idx];
      e.strokes_m.assign(db.strokes_m.begin() + idx * na, db.strokes_m.begin() + (idx + 1) * na);
      e.actuator_status.assign(db.actuator_status.begin() + idx * na, db.actuator_status.begin() + (idx + 1) * na);
      if (have[idx]) {
        const EntryRecord& o = entries[idx];
        const bool same = o.status == e.status && std::memcmp(o.strokes_m.data(), e.strokes_m.data(), na * sizeof(double)) == 0;
        if (!same)
          throw std::runtime_error(fmt::format("{}: entry (temperature {}, apex {}) differs from another shard's copy; not merged",
                                               inputs[k], e.t_index, e.p_index));
        continue;
      }
      entries[idx] = std::move(e);
      have[idx] = true;
    }
  }
  const size_t pending = static_cast<size_t>(std::count(have.begin(), have.end(), false));
  if (pending > 0 && !allow_incomplete) {
    std::string missing;
    if (const int n = ShardCount(shards_seen[0]); n > 0)
      for (int s = 1; s <= n; ++s)
        if (std::find(shards_seen.begin(), shards_seen.end(), fmt::format("{}/{}", s, n)) == shards_seen.end())
          missing += fmt::format("{}{}/{}", missing.empty() ? "" : ", ", s, n);
    throw std::runtime_error(
        fmt::format("merge: the set is incomplete: {} of {} entries are pending after merging {} inputs ({}); not "
                    "merged (give --allow-incomplete to write a partial database)",
                    pending, have.size(), inputs.size(),
                    missing.empty() ? "every shard is present but some are unfinished: resume them" : "shards not given: " + missing));
  }
  std::vector<EntryRecord> list;
  for (size_t k = 0; k < entries.size(); ++k)
    if (have[k]) list.push_back(std::move(entries[k]));
  DatabaseHeader h = first.header;
  h.shard = "1/1";
  h.build_options_json = shard_free(h.build_options_json) + "\"shard\": \"1/1\", \"merged_from\": " + std::to_string(inputs.size()) + "}";
  h.finished_utc.clear();
  std::vector<std::string> stale = RemoveStaleTemporaries(out_path);
  WriteDatabase(out_path, h, list, write);
  return stale;
}

}  // namespace fastcal::database
