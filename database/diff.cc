#include "database/diff.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::database {

DatabaseDiff DiffDatabases(const Database& a, const Database& b) {
  const DatabaseHeader &ha = a.header, &hb = b.header;
  if (ha.layout_sha256 != hb.layout_sha256 || a.num_points != b.num_points || a.num_temperatures != b.num_temperatures)
    throw std::invalid_argument(
        fmt::format("the databases have different layouts or temperature lists (layout sha256 {}, {} x {} vs {}, {} x {})",
                    ha.layout_sha256, a.num_points, a.num_temperatures, hb.layout_sha256, b.num_points, b.num_temperatures));
  if (a.num_actuators != b.num_actuators || ha.actuator_ids != hb.actuator_ids)
    throw std::invalid_argument(fmt::format("the databases have different actuators ({} vs {})", a.num_actuators, b.num_actuators));
  if (a.strokes_m.empty() || b.strokes_m.empty() || a.actuator_status.empty() || b.actuator_status.empty())
    throw std::invalid_argument("diff: the stroke tables must be loaded");
  DatabaseDiff d;
  auto field = [&](const char* name, const std::string& x, const std::string& y) {
    if (x != y) d.header_differences.push_back(fmt::format("{}: {} -> {}", name, x, y));
  };
  field("model_name", ha.model_name, hb.model_name);
  field("model_sha256", ha.model_sha256, hb.model_sha256);
  if (ha.model_text != hb.model_text) d.header_differences.push_back("model_text: differs");
  field("build_options", ha.build_options_json, hb.build_options_json);
  field("software_version", ha.software_version, hb.software_version);
  const int nt = a.num_temperatures, np = a.num_points, na = a.num_actuators;
  d.entries.resize(static_cast<size_t>(nt) * np);
  double ss = 0;
  long count = 0;
  for (int t = 0; t < nt; ++t)
    for (int p = 0; p < np; ++p) {
      const size_t k = static_cast<size_t>(t) * np + p;
      EntryDiff& e = d.entries[k];
      e.t_index = t, e.p_index = p;
      const bool ca = a.status[k] == EntryStatus::kConverged, cb = b.status[k] == EntryStatus::kConverged;
      e.became_failed = ca && b.status[k] == EntryStatus::kFailed;
      e.became_converged = !ca && cb;
      e.became_unsafe = a.reports[k].safe && !b.reports[k].safe && cb;
      e.released_change = b.reports[k].released_count - a.reports[k].released_count;
      d.became_failed += e.became_failed, d.became_converged += e.became_converged, d.became_unsafe += e.became_unsafe;
      d.gained_released += e.released_change > 0;
      if (!(ca && cb)) continue;
      e.both_converged = true;
      ++d.compared;
      const double *sa = a.Strokes(t, p), *sb = b.Strokes(t, p);
      double s = 0;
      for (int i = 0; i < na; ++i) {
        const double x = std::abs(sb[i] - sa[i]);
        s += x * x;
        if (x > e.max_m) e.max_m = x, e.max_actuator = i;
      }
      e.rms_m = std::sqrt(s / na);
      ss += s, count += na;
      if (e.max_m > d.max_m) d.max_m = e.max_m, d.max_entry = static_cast<int>(k);
    }
  d.rms_m = count ? std::sqrt(ss / count) : 0;
  return d;
}

}  // namespace fastcal::database
