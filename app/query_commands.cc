#include "app/query_commands.h"

#include "app/common.h"
#include "interp/interpolator.h"
#include "models/csv.h"

#include <cmath>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace fastcal::app {

using nlohmann::json;

namespace {

// The status as printed: "ok_unsafe" for strokes that use an unsafe entry.
std::string StatusName(const interp::QueryResult& r) { return r.ok() && r.any_unsafe ? "ok_unsafe" : interp::QueryStatusName(r.status); }

json ResultJson(const interp::QueryResult& r, const std::vector<std::string>& ids, double az, double zen, double t) {
  json j = {{"azimuth_deg", az},
            {"zenith_deg", zen},
            {"temperature_c", t},
            {"status", StatusName(r)},
            {"message", r.message},
            {"triangle", r.triangle},
            {"any_released", r.any_released},
            {"any_unsafe", r.any_unsafe},
            {"rim_sliver", r.rim_sliver}};
  if (r.triangle >= 0) {
    j["point_ids"] = r.point_ids;
    j["spatial_weights"] = r.spatial_weights;
    j["temperature_weights"] = r.temperature_weights;
  }
  if (r.ok()) {
    json s = json::object();
    for (size_t a = 0; a < ids.size(); ++a) s[ids[a]] = r.strokes_m[static_cast<int>(a)];
    j["strokes_m"] = std::move(s);
  }
  return j;
}

}  // namespace

void RunQuery(const QueryArgs& a) {
  if (a.format != "csv" && a.format != "json") throw std::runtime_error(fmt::format("--format '{}' is unknown (csv or json)", a.format));
  interp::Method method = interp::Method::kImproved;
  if (!interp::ParseMethod(a.method, &method))
    throw std::runtime_error(fmt::format("--method '{}' is unknown (improved, initial or edge-model)", a.method));
  struct Q {
    double az, zen, t;
  };
  std::vector<Q> qs;
  if (!a.batch.empty()) {
    const models::CsvTable t = models::CsvTable::Read(a.batch, {"azimuth_deg", "zenith_deg", "temperature_c"});
    for (size_t k = 0; k < t.rows.size(); ++k) qs.push_back({t.Number(k, 0), t.Number(k, 1), t.Number(k, 2)});
  } else {
    if (std::isnan(a.azimuth_deg) || std::isnan(a.zenith_deg) || std::isnan(a.temperature_c))
      throw std::runtime_error("give --azimuth-deg, --zenith-deg and --temperature-c (finite numbers), or --batch FILE");
    qs.push_back({RequireFinite("--azimuth-deg", a.azimuth_deg), RequireFinite("--zenith-deg", a.zenith_deg),
                  RequireFinite("--temperature-c", a.temperature_c)});
  }
  if (!a.out.empty())
    CheckOutputPath("--out", a.out, {a.db, a.batch},
                    {{"id,stroke_m", "azimuth_deg,zenith_deg,temperature_c,status"}, "\"format\": \"fastcal-query"}, a.overwrite);
  const auto ip = interp::Interpolator::Open(a.db);
  const auto& ids = ip->header().actuator_ids;
  std::string out;
  json all = json::array();
  int refused = 0;
  std::string first_refusal;
  if (a.format == "csv") {
    if (a.batch.empty()) {
      out = "id,stroke_m\n";
    } else {
      out = "azimuth_deg,zenith_deg,temperature_c,status,reason,any_released,any_unsafe";
      for (const auto& id : ids) out += "," + id;
      out += "\n";
    }
  }
  for (const Q& q : qs) {
    interp::QueryResult r = ip->Query(q.az, q.zen, q.t, method);
    if (r.ok() && r.any_unsafe && a.refuse_unsafe) {
      r.status = interp::QueryStatus::kUnsafeEntries;
      r.message =
          fmt::format("triangle {} uses entries that break a safety limit (stored safe = 0); refused (--refuse-unsafe)", r.triangle);
    }
    if (!r.ok()) {
      if (++refused == 1) first_refusal = fmt::format("{}: {}", interp::QueryStatusName(r.status), r.message);
      spdlog::error("query (az {}, zen {}, T {}): {}: {}", q.az, q.zen, q.t, interp::QueryStatusName(r.status), r.message);
    } else if (r.any_unsafe) {
      spdlog::warn("query (az {}, zen {}, T {}): ok_unsafe: entries that break a safety limit contribute (--refuse-unsafe refuses)", q.az,
                   q.zen, q.t);
    } else if (r.any_released) {
      spdlog::warn("query (az {}, zen {}, T {}): entries with released nodes contribute", q.az, q.zen, q.t);
    }
    if (a.format == "json") {
      all.push_back(ResultJson(r, ids, q.az, q.zen, q.t));
    } else if (a.batch.empty()) {
      if (r.ok())
        for (size_t i = 0; i < ids.size(); ++i) out += ids[i] + "," + models::ExactDouble(r.strokes_m[static_cast<int>(i)]) + "\n";
    } else {
      // reason: the status name of a refusal (no commas), empty for ok and ok_unsafe.
      out += fmt::format("{},{},{},{},{},{},{}", models::ExactDouble(q.az), models::ExactDouble(q.zen), models::ExactDouble(q.t),
                         r.ok() ? (r.any_unsafe ? "ok_unsafe" : "ok") : "refused", r.ok() ? "" : interp::QueryStatusName(r.status),
                         r.any_released ? 1 : 0, r.any_unsafe ? 1 : 0);
      for (size_t i = 0; i < ids.size(); ++i)
        out += "," + (r.ok() ? models::ExactDouble(r.strokes_m[static_cast<int>(i)]) : std::string("nan"));
      out += "\n";
    }
  }
  if (a.format == "json") {
    // One query: its result object with the header fields; a batch: the header and
    // "results", one object per row (docs/formats.md).
    json doc = a.batch.empty() ? all[0] : json::object();
    doc["format"] = a.batch.empty() ? "fastcal-query" : "fastcal-query-batch";
    doc["format_version"] = 1;
    doc["database"] = DatabaseIdentityJson(a.db, ip->header());
    doc["method"] = a.method;
    if (!a.batch.empty()) {
      doc["refused"] = refused;
      doc["results"] = std::move(all);
    }
    out = doc.dump(1) + "\n";
  }
  // A refused single query writes nothing; a batch writes every row (refused rows
  // marked). Either way the exit code is kExitRefused (3), apart from errors (1).
  if (refused > 0 && a.batch.empty()) ExitWith(kExitRefused, "the query was refused (" + first_refusal + "); nothing written");
  if (a.out.empty())
    fmt::print("{}", out);
  else
    WriteFileAtomically(a.out, out);
  if (refused > 0)
    ExitWith(kExitRefused,
             fmt::format("{} of {} queries were refused (marked 'refused'; the first: {})", refused, qs.size(), first_refusal));
}

void AddQueryOptions(CLI::App* cmd, QueryArgs* a) {
  AddDatabaseOption(cmd, &a->db, "Database (HDF5)");
  cmd->add_option("--azimuth-deg", a->azimuth_deg, "Source azimuth, from +x toward +y [deg]");
  cmd->add_option("--zenith-deg", a->zenith_deg, "Source zenith angle [deg]");
  cmd->add_option("--temperature-c", a->temperature_c, "Ambient temperature [degC]");
  cmd->add_option("--batch", a->batch, "CSV of queries: azimuth_deg,zenith_deg,temperature_c [deg, deg, degC]");
  cmd->add_option(
         "--method", a->method,
         "improved (interpolate S_C, eq. 13), initial (interpolate S) or edge-model (carries the aperture edge: per-actuator gain and step fitted at open, docs/interpolation.md)")
      ->capture_default_str();
  cmd->add_option("--format", a->format, "Output: csv (id,stroke_m [m]; batch: one row per query) or json")->capture_default_str();
  cmd->add_option("--out", a->out, "Output file (default: standard output); never one of the inputs");
  cmd->add_flag("--overwrite", a->overwrite, "Replace an existing --out that is not a query output");
  cmd->add_flag("--refuse-unsafe", a->refuse_unsafe,
                "Refuse a query whose triangle uses an entry that breaks a safety limit (default: answer with status ok_unsafe)");
}

}  // namespace fastcal::app
