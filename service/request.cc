#include "service/request.h"

#include <fmt/format.h>

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <set>

namespace fastcal::service {

using nlohmann::json;

namespace {

bool Fail(std::string* why, const std::string& m) {
  if (why) *why = m;
  return false;
}

// A finite JSON number in [lo, hi].
bool Number(const json& j, const char* key, double lo, double hi, double* out, std::string* why) {
  const auto it = j.find(key);
  if (it == j.end()) return Fail(why, fmt::format("'{}' is missing", key));
  if (!it->is_number()) return Fail(why, fmt::format("'{}' must be a number, not {}", key, it->type_name()));
  const double v = it->get<double>();
  if (!std::isfinite(v) || v < lo || v > hi) return Fail(why, fmt::format("'{}' = {} is outside [{}, {}]", key, v, lo, hi));
  *out = v;
  return true;
}

bool Bool(const json& j, const char* key, bool* out, std::string* why) {
  const auto it = j.find(key);
  if (it == j.end()) return true;
  if (!it->is_boolean()) return Fail(why, fmt::format("'{}' must be true or false, not {}", key, it->type_name()));
  *out = it->get<bool>();
  return true;
}

bool ParseMethod(const std::string& s, interp::Method* m, std::string* why) {
  if (!interp::ParseMethod(s, m))
    return Fail(why, fmt::format("'method' = '{}' is not 'improved', 'initial' or 'edge-model'", s.substr(0, 64)));
  return true;
}

bool ParseMotion(const std::string& s, bool* slewing, std::string* why) {
  if (s == "tracking")
    *slewing = false;
  else if (s == "slewing")
    *slewing = true;
  else
    return Fail(why, fmt::format("'motion' = '{}' is not 'tracking' or 'slewing'", s.substr(0, 64)));
  return true;
}

bool ValidStream(const std::string& s, std::string* why) {
  if (s.empty() || s.size() > 64) return Fail(why, "'stream' must have 1 to 64 characters");
  for (const char c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-'))
      return Fail(why, "'stream' may contain only letters, digits, '.', '_' and '-'");
  return true;
}

bool OnlyKeys(const json& j, const std::set<std::string>& allowed, const char* what, std::string* why) {
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!allowed.count(it.key())) return Fail(why, fmt::format("unknown field '{}' in {}", it.key().substr(0, 64), what));
  return true;
}

constexpr double kTimeMax = 1e12;  // [s]: any clock (Unix time, uptime) fits

// The apex, temperature and method of one query object.
bool ParsePoint(const json& j, QueryRequest* q, std::string* why) {
  if (!Number(j, "azimuth_deg", -720, 720, &q->azimuth_deg, why) || !Number(j, "zenith_deg", 0, 90, &q->zenith_deg, why) ||
      !Number(j, "temperature_c", -1000, 1000, &q->temperature_c, why))
    return false;
  if (const auto it = j.find("method"); it != j.end()) {
    if (!it->is_string()) return Fail(why, fmt::format("'method' must be a string, not {}", it->type_name()));
    if (!ParseMethod(it->get<std::string>(), &q->method, why)) return false;
  }
  return true;
}

bool StrictNumber(const std::string& s, double* out) {
  if (s.empty() || s.size() > 64 || std::isspace(static_cast<unsigned char>(s[0]))) return false;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(v)) return false;
  *out = v;
  return true;
}

}  // namespace

bool ParseQuery(const json& body, int num_actuators, QueryRequest* q, std::string* why) {
  *q = QueryRequest{};
  if (!body.is_object()) return Fail(why, fmt::format("the body must be a JSON object, not {}", body.type_name()));
  if (!OnlyKeys(body, {"azimuth_deg", "zenith_deg", "temperature_c", "method", "weights", "motion", "time_s", "stream", "previous"},
                "the query", why))
    return false;
  if (!ParsePoint(body, q, why) || !Bool(body, "weights", &q->weights, why)) return false;
  if (const auto it = body.find("motion"); it != body.end()) {
    if (!it->is_string()) return Fail(why, fmt::format("'motion' must be a string, not {}", it->type_name()));
    if (!ParseMotion(it->get<std::string>(), &q->slewing, why)) return false;
  }
  if (body.contains("time_s")) {
    double t = 0;
    if (!Number(body, "time_s", -kTimeMax, kTimeMax, &t, why)) return false;
    q->time_s = t;
  }
  if (const auto it = body.find("stream"); it != body.end()) {
    if (!it->is_string()) return Fail(why, fmt::format("'stream' must be a string, not {}", it->type_name()));
    q->stream = it->get<std::string>();
    if (!ValidStream(q->stream, why)) return false;
  }
  if (const auto it = body.find("previous"); it != body.end()) {
    const json& p = *it;
    if (!q->stream.empty()) return Fail(why, "give 'previous' or 'stream', not both");
    if (!p.is_object()) return Fail(why, fmt::format("'previous' must be an object, not {}", p.type_name()));
    if (!OnlyKeys(p, {"strokes_m", "time_s"}, "'previous'", why)) return false;
    double t = 0;
    if (!Number(p, "time_s", -kTimeMax, kTimeMax, &t, why)) return Fail(why, "previous." + *why);
    q->previous_time_s = t;
    const auto s = p.find("strokes_m");
    if (s == p.end() || !s->is_array()) return Fail(why, "'previous.strokes_m' must be an array of strokes [m]");
    if (static_cast<int>(s->size()) != num_actuators)
      return Fail(why, fmt::format("'previous.strokes_m' has {} values; the database has {} actuators", s->size(), num_actuators));
    q->previous_strokes_m.reserve(num_actuators);
    for (size_t a = 0; a < s->size(); ++a) {
      const json& v = (*s)[a];
      if (!v.is_number() || !std::isfinite(v.get<double>()) || std::abs(v.get<double>()) > 1e3)
        return Fail(why, fmt::format("'previous.strokes_m'[{}] must be a finite number of metres (|value| <= 1000)", a));
      q->previous_strokes_m.push_back(v.get<double>());
    }
    if (!q->time_s) return Fail(why, "'time_s' (of this command) is required with 'previous'");
    if (!(*q->time_s > t)) return Fail(why, fmt::format("'time_s' ({}) must be later than 'previous.time_s' ({})", *q->time_s, t));
  }
  return true;
}

bool ParseQueryParams(const std::multimap<std::string, std::string>& params, QueryRequest* q, std::string* why) {
  *q = QueryRequest{};
  json j = json::object();
  for (const auto& [key, value] : params) {
    if (params.count(key) > 1) return Fail(why, fmt::format("parameter '{}' is given more than once", key.substr(0, 64)));
    if (key == "azimuth_deg" || key == "zenith_deg" || key == "temperature_c" || key == "time_s") {
      double v = 0;
      if (!StrictNumber(value, &v)) return Fail(why, fmt::format("parameter '{}' = '{}' is not a finite number", key, value.substr(0, 64)));
      j[key] = v;
    } else if (key == "method" || key == "stream" || key == "motion") {
      j[key] = value;
    } else if (key == "weights") {
      if (value != "true" && value != "false" && value != "1" && value != "0")
        return Fail(why, fmt::format("parameter 'weights' = '{}' is not true or false", value.substr(0, 64)));
      j[key] = value == "true" || value == "1";
    } else {
      return Fail(why, fmt::format("unknown parameter '{}'", key.substr(0, 64)));
    }
  }
  return ParseQuery(j, 0, q, why);
}

bool ParseBatch(const json& body, int max_batch, BatchRequest* b, std::string* why) {
  *b = BatchRequest{};
  if (!body.is_object()) return Fail(why, fmt::format("the body must be a JSON object, not {}", body.type_name()));
  if (!OnlyKeys(body, {"queries", "weights"}, "the batch", why) || !Bool(body, "weights", &b->weights, why)) return false;
  const auto it = body.find("queries");
  if (it == body.end() || !it->is_array()) return Fail(why, "'queries' must be an array of queries");
  if (it->empty() || static_cast<int>(it->size()) > max_batch)
    return Fail(why, fmt::format("'queries' has {} items; give 1 to {}", it->size(), max_batch));
  b->queries.resize(it->size());
  for (size_t k = 0; k < it->size(); ++k) {
    const json& item = (*it)[k];
    std::string w;
    if (!item.is_object()) return Fail(why, fmt::format("queries[{}] must be an object, not {}", k, item.type_name()));
    if (!OnlyKeys(item, {"azimuth_deg", "zenith_deg", "temperature_c", "method"}, fmt::format("queries[{}]", k).c_str(), &w) ||
        !ParsePoint(item, &b->queries[k], &w))
      return Fail(why, fmt::format("queries[{}]: {}", k, w));
    b->queries[k].weights = b->weights;
  }
  return true;
}

bool ParseReload(const json& body, ReloadRequest* r, std::string* why) {
  *r = ReloadRequest{};
  if (body.is_null()) return true;  // an empty body: reload the current file's name
  if (!body.is_object()) return Fail(why, fmt::format("the body must be a JSON object, not {}", body.type_name()));
  if (!OnlyKeys(body, {"file", "force", "allow_failed"}, "the reload", why)) return false;
  if (const auto it = body.find("file"); it != body.end()) {
    if (!it->is_string()) return Fail(why, fmt::format("'file' must be a string, not {}", it->type_name()));
    r->file = it->get<std::string>();
    if (!IsPlainFileName(r->file))
      return Fail(why, fmt::format("'file' = '{}' is not a plain file name inside the database directory", r->file.substr(0, 256)));
  }
  return Bool(body, "force", &r->force, why) && Bool(body, "allow_failed", &r->allow_failed, why);
}

bool IsPlainFileName(const std::string& name) {
  if (name.empty() || name.size() > 255 || name == "." || name == "..") return false;
  return name.find('/') == std::string::npos && name.find('\0') == std::string::npos;
}

}  // namespace fastcal::service
