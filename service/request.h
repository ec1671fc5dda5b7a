// The query requests of the service's /v1 API (docs/service.md, docs/service-openapi.yaml)
// and their strict parsing: every field checked for presence, type and range; unknown
// fields refused (a typo must not silently drop a safety input). Parsing never throws:
// a malformed request yields false and a message naming the field and what is wrong.
#pragma once

#include "interp/interpolator.h"

#include <nlohmann/json.hpp>

#include <map>
#include <optional>
#include <string>
#include <vector>

namespace fastcal::service {

struct QueryRequest {
  double azimuth_deg = 0;    // source azimuth from +x toward +y [deg], finite, |value| <= 720
  double zenith_deg = 0;     // source zenith angle [deg], in [0, 90]
  double temperature_c = 0;  // ambient temperature [degC], finite, |value| <= 1000
  interp::Method method = interp::Method::kImproved;
  bool weights = false;  // add triangle, point ids, spatial and temperature weights to the answer
  // Speed check (single queries only):
  bool slewing = false;                    // "motion": "slewing" checks against the slewing limit, else tracking
  std::optional<double> time_s;            // time of this command [s] (client's clock)
  std::string stream;                      // client stream id (server keeps its last OK command), <= 64 chars [A-Za-z0-9._-]
  std::vector<double> previous_strokes_m;  // previous command, one per actuator (empty: none)
  std::optional<double> previous_time_s;   // its time [s]
};

struct BatchRequest {
  std::vector<QueryRequest> queries;  // 1..max_batch items (no speed fields)
  bool weights = false;
};

// A JSON body of POST /v1/query. `num_actuators`: length required of previous.strokes_m.
bool ParseQuery(const nlohmann::json& body, int num_actuators, QueryRequest* q, std::string* why);
// The query string of GET /v1/query (azimuth_deg, zenith_deg, temperature_c, method,
// weights, stream, time_s, motion); each key at most once, unknown keys refused.
bool ParseQueryParams(const std::multimap<std::string, std::string>& params, QueryRequest* q, std::string* why);
// A JSON body of POST /v1/query/batch: {"queries": [...], "weights": bool}.
bool ParseBatch(const nlohmann::json& body, int max_batch, BatchRequest* b, std::string* why);

// The reload request: {"file": name in --db-dir, "force": bool, "allow_failed": bool}.
struct ReloadRequest {
  std::string file;           // plain file name inside the server's db_dir (empty: the current one's name)
  bool force = false;         // accept another model family (model_name)
  bool allow_failed = false;  // accept a database with failed entries
};
bool ParseReload(const nlohmann::json& body, ReloadRequest* r, std::string* why);

// True if `name` is a plain file name: 1..255 bytes, no '/', no NUL, not "." or "..".
bool IsPlainFileName(const std::string& name);

}  // namespace fastcal::service
