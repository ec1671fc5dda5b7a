#include "database/merge.h"

#include <cstring>
#include <filesystem>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::database {

namespace fs = std::filesystem;

void MergeDatabases(const std::vector<std::string>& inputs, const std::string& out_path, bool overwrite, const WriteOptions& write) {
  if (inputs.empty()) throw std::invalid_argument("merge: no input databases");
  if (std::string why; !write.Check(&why)) throw std::invalid_argument("merge: WriteOptions: " + why);
  if (fs::exists(out_path) && !overwrite) throw std::runtime_error(fmt::format("{}: exists; use --overwrite to replace it", out_path));
  Database first = ReadDatabase(inputs[0]);
  const int nt = first.num_temperatures, np = first.num_points, na = first.num_actuators;
  std::vector<EntryRecord> entries(static_cast<size_t>(nt) * np);
  std::vector<bool> have(entries.size(), false);
  auto shard_free = [](const std::string& opts) {
    const auto at = opts.find("\"shard\"");
    return at == std::string::npos ? opts : opts.substr(0, at);
  };
  for (size_t k = 0; k < inputs.size(); ++k) {
    Database db = k == 0 ? std::move(first) : ReadDatabase(inputs[k]);
    if (k == 0) first.header = db.header;
    const DatabaseHeader& h = db.header;
    if (h.model_sha256 != first.header.model_sha256 || h.layout_sha256 != first.header.layout_sha256 ||
        shard_free(h.build_options_json) != shard_free(first.header.build_options_json) || db.num_actuators != na)
      throw std::runtime_error(fmt::format("{}: comes from another model, layout or options than {}; not merged", inputs[k], inputs[0]));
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
  std::vector<EntryRecord> list;
  for (size_t k = 0; k < entries.size(); ++k)
    if (have[k]) list.push_back(std::move(entries[k]));
  DatabaseHeader h = first.header;
  h.shard = "1/1";
  h.build_options_json = shard_free(h.build_options_json) + "\"shard\": \"1/1\", \"merged_from\": " + std::to_string(inputs.size()) + "}";
  h.finished_utc.clear();
  WriteDatabase(out_path, h, list, write);
}

}  // namespace fastcal::database
