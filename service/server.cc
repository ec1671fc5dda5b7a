#include "service/server.h"

#include "service/guarded_http.h"
#include "service/json_number.h"

#include "database/database.h"
#include "geometry/paraboloid.h"
#include "interp/interpolator.h"
#include "util/utc_time.h"

#include <fmt/compile.h>
#include <fmt/format.h>
#include <httplib.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include <arpa/inet.h>
#include <malloc.h>
#include <pthread.h>
#include <signal.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <future>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>

namespace fastcal::service {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

static_assert(std::numeric_limits<double>::is_iec559, "the binary body is IEEE-754 float64");
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the binary body is written as little-endian from memory");

// ---------------------------------------------------------------------------------
// Options

bool IsLoopbackAddress(const std::string& address) {
  if (address == "localhost" || address == "::1") return true;
  in_addr a{};
  if (inet_pton(AF_INET, address.c_str(), &a) != 1) return false;
  return (ntohl(a.s_addr) >> 24) == 127;
}

bool ServerOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (db_path.empty()) return fail("db_path is empty: name the database to serve");
  if (listen_address.empty()) return fail("listen_address is empty");
  if (!IsLoopbackAddress(listen_address) && token_file.empty())
    return fail(
        fmt::format("listen_address '{}' is not a loopback address: give token_file (a bearer token) to listen on it", listen_address));
  if (port < 0 || port > 65535) return fail(fmt::format("port {} is outside 0..65535", port));
  if (threads < 1 || threads > 1024) return fail(fmt::format("threads {} is outside 1..1024", threads));
  if (max_body_bytes < 1024 || max_body_bytes > (size_t{1} << 30))
    return fail(fmt::format("max_body_bytes {} is outside 1 KiB..1 GiB", max_body_bytes));
  if (max_header_bytes < 256 || max_header_bytes > (size_t{1} << 20))
    return fail(fmt::format("max_header_bytes {} is outside 256..1 MiB", max_header_bytes));
  if (max_batch < 1 || max_batch > 100000) return fail(fmt::format("max_batch {} is outside 1..100000", max_batch));
  auto seconds = [&](const char* name, double v, double lo, double hi) {
    return std::isfinite(v) && v >= lo && v <= hi ? true : fail(fmt::format("{} {} s is outside [{}, {}] s", name, v, lo, hi));
  };
  if (!seconds("read_timeout_s", read_timeout_s, 0.001, 3600) || !seconds("write_timeout_s", write_timeout_s, 0.001, 3600) ||
      !seconds("max_request_s", max_request_s, 0.001, 3600) || !seconds("keep_alive_timeout_s", keep_alive_timeout_s, 1, 3600))
    return false;
  if (keep_alive_max_count < 1) return fail(fmt::format("keep_alive_max_count {} must be >= 1", keep_alive_max_count));
  if (max_streams < 0 || max_streams > 1000000) return fail(fmt::format("max_streams {} is outside 0..1000000", max_streams));
  if (open_threads < 0 || reload_threads < 0) return fail("open_threads and reload_threads must be >= 0 (0: all cores)");
  std::string w;
  if (!limits.Check(&w)) return fail("limits: " + w);
  return true;
}

std::string ReloadSummary::BriefReport() const {
  return fmt::format("reload {} (HTTP {}): {}; serving '{}' generation {} (created {}); open {:.3f} s, verify {:.3f} s, total {:.3f} s",
                     ok ? "done" : "refused", http_status, message, identity.file, identity.generation, identity.created_utc, open_s,
                     verify_s, total_s);
}

// ---------------------------------------------------------------------------------
// A database in service

struct Server::Loaded {
  std::unique_ptr<interp::Interpolator> interp;
  DatabaseIdentity identity;
  std::string path;  // as opened
  SafetyLimits limits;
  int failed_entries = 0;
  std::string identity_json;  // {"file": ..., ...}: spliced into every JSON answer
  std::string loaded_utc;
};

namespace {

double Seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

// A refusal of a reload with its HTTP status.
struct ReloadError : std::runtime_error {
  ReloadError(int status, const std::string& m) : std::runtime_error(m), http_status(status) {}
  int http_status;
};

// Opens `path` and verifies it: the format (ReadDatabase's checks), complete, no failed
// entry unless allowed, limits readable; against `current` (if any): the same actuator
// ids, the same model family unless forced. Throws ReloadError (422) naming the file.
std::shared_ptr<const Server::Loaded> OpenVerified(const std::string& path, const std::string& name, const Server::Loaded* current,
                                                   bool force, bool allow_failed, int threads, const LimitDefaults& defaults,
                                                   int generation, double* open_s, double* verify_s) {
  const auto t0 = Clock::now();
  database::Database head;
  try {
    head = database::ReadDatabase(path, false);
  } catch (const std::exception& e) {
    throw ReloadError(422, e.what());
  }
  const int n = head.num_temperatures * head.num_points;
  int pending = 0, failed = 0;
  for (const database::EntryStatus s : head.status) {
    pending += s == database::EntryStatus::kPending;
    failed += s == database::EntryStatus::kFailed;
  }
  if (!head.complete || pending > 0)
    throw ReloadError(422, fmt::format("'{}' is incomplete: {} of {} entries pending (complete = {})", name, pending, n, head.complete));
  if (failed > 0 && !allow_failed)
    throw ReloadError(422, fmt::format("'{}' has {} failed entries of {}; allow_failed accepts it", name, failed, n));
  if (current) {
    const auto& want = current->interp->header().actuator_ids;
    const auto& got = head.header.actuator_ids;
    if (want != got) {
      size_t i = 0;
      while (i < want.size() && i < got.size() && want[i] == got[i]) ++i;
      throw ReloadError(
          422, fmt::format("'{}' is foreign: its {} actuator ids differ from the {} in service (first at index {}: '{}' vs '{}')", name,
                           got.size(), want.size(), i, i < got.size() ? got[i] : "", i < want.size() ? want[i] : ""));
    }
    if (!force && head.header.model_name != current->identity.model_name)
      throw ReloadError(422, fmt::format("'{}' is of model '{}', the database in service of '{}'; force accepts it", name,
                                         head.header.model_name, current->identity.model_name));
  }
  SafetyLimits limits;
  try {
    limits = ResolveLimits(head.header.model_text, defaults);
  } catch (const std::exception& e) {
    throw ReloadError(422, fmt::format("'{}': {}", name, e.what()));
  }
  const auto t1 = Clock::now();
  auto out = std::make_shared<Server::Loaded>();
  try {
    interp::OpenOptions oo;
    oo.threads = threads;
    // The edge model is fitted here, in the loader (the background reload thread or
    // the start), so that the first edge-model request does not pay for it.
    oo.fit_edge_model = true;
    out->interp = interp::Interpolator::Open(path, oo);
  } catch (const std::exception& e) {
    throw ReloadError(422, e.what());
  }
  const auto t2 = Clock::now();
  const auto& h = out->interp->header();
  if (h.created_utc != head.header.created_utc || h.model_sha256 != head.header.model_sha256 || h.actuator_ids != head.header.actuator_ids)
    throw ReloadError(422, fmt::format("'{}' changed while it was being opened; try again", name));
  out->identity = {name, h.model_name, h.model_sha256, h.layout_sha256, h.created_utc, generation};
  out->path = path;
  out->limits = limits;
  out->failed_entries = failed;
  out->loaded_utc = util::UtcNow();
  out->identity_json = json{
      {"file", name},
      {"model_name", h.model_name},
      {"model_sha256", h.model_sha256},
      {"layout_sha256", h.layout_sha256},
      {"created_utc", h.created_utc},
      {"generation",
       generation}}.dump();
  *open_s = Seconds(t1, t2);
  *verify_s = Seconds(t0, t1);
  return out;
}

std::string ReadToken(const std::string& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("token_file '{}' cannot be read: {}", file, std::strerror(errno)));
  std::stringstream ss;
  ss << in.rdbuf();
  std::string t = ss.str();
  while (!t.empty() && (t.back() == '\n' || t.back() == '\r' || t.back() == ' ' || t.back() == '\t')) t.pop_back();
  if (t.size() < 16)
    throw std::runtime_error(fmt::format("token_file '{}' holds a token of {} characters; use at least 16", file, t.size()));
  for (const char c : t)
    if (c <= ' ' || c > '~')
      throw std::runtime_error(fmt::format("token_file '{}': the token must be printable ASCII without spaces", file));
  return t;
}

bool ConstantTimeEqual(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char d = 0;
  for (size_t i = 0; i < a.size(); ++i) d |= static_cast<unsigned char>(a[i] ^ b[i]);
  return d == 0;
}

AnswerStatus FromQueryStatus(interp::QueryStatus s) {
  switch (s) {
    case interp::QueryStatus::kOk:
      return AnswerStatus::kOk;
    case interp::QueryStatus::kOutsideCap:
      return AnswerStatus::kOutsideCap;
    case interp::QueryStatus::kOutsideLayout:
      return AnswerStatus::kOutsideLayout;
    case interp::QueryStatus::kTemperatureOutOfRange:
      return AnswerStatus::kTemperatureOutOfRange;
    case interp::QueryStatus::kInvalidInput:
      return AnswerStatus::kInvalidInput;
    case interp::QueryStatus::kFailedEntries:
    case interp::QueryStatus::kUnsafeEntries:  // set by callers that refuse unsafe answers, never by Query
      return AnswerStatus::kFailedEntries;
  }
  return AnswerStatus::kInvalidInput;
}

// Per-request state of a worker thread (one request at a time per thread).
struct RequestContext {
  bool active = false;
  Clock::time_point start;
  std::string id;
  Route route = Route::kOther;
};
thread_local RequestContext tl_request;

Route RouteOf(const std::string& path) {
  if (path == "/v1/query") return Route::kQuery;
  if (path == "/v1/query/batch") return Route::kQueryBatch;
  if (path == "/v1/info") return Route::kInfo;
  if (path == "/healthz") return Route::kHealthz;
  if (path == "/readyz") return Route::kReadyz;
  if (path == "/v1/reload") return Route::kReload;
  if (path == "/metrics") return Route::kMetrics;
  return Route::kOther;
}

bool ValidRequestId(const std::string& s) {
  if (s.empty() || s.size() > 64) return false;
  for (const char c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.')) return false;
  return true;
}

// What the answer to one query says (before encoding).
struct Evaluated {
  AnswerStatus status = AnswerStatus::kInvalidInput;
  std::string message;
  int out_of_range = 0;
  std::vector<int> out_of_range_first;  // up to 16 actuator indices
  bool has_speed = false;
  double max_speed_m_per_s = 0, dt_s = 0, limit_m_per_s = 0;
  int max_speed_actuator = -1;
  bool above_tracking = false, above_slewing = false;
};

void AppendJsonString(fmt::memory_buffer* b, const std::string& s) {
  const std::string d = json(s).dump(-1, ' ', false, json::error_handler_t::replace);
  b->append(d.data(), d.data() + d.size());
}

// Doubles: exact, fast (service/json_number.h), written straight into the buffer.
void AppendNumbers(fmt::memory_buffer* b, const double* begin, const double* end) {
  const size_t at = b->size();
  b->resize(at + 2 + static_cast<size_t>(end - begin) * (kMaxJsonNumberChars + 1));
  char* const start = b->data() + at;
  char* p = start;
  *p++ = '[';
  for (const double* it = begin; it != end; ++it) {
    if (it != begin) *p++ = ',';
    p = WriteJsonNumber(p, *it);
  }
  *p++ = ']';
  b->resize(at + static_cast<size_t>(p - start));
}

template <typename It>
void AppendNumbers(fmt::memory_buffer* b, It begin, It end) {
  b->push_back('[');
  for (It it = begin; it != end; ++it) {
    if (it != begin) b->push_back(',');
    fmt::format_to(std::back_inserter(*b), FMT_COMPILE("{}"), *it);  // shortest round-trip decimal
  }
  b->push_back(']');
}

// Accept: 1 binary, 0 JSON, -1 neither (q-values are not weighed: octet-stream wins if named).
int Negotiate(const std::string& accept) {
  if (accept.empty()) return 0;
  if (accept.find("application/octet-stream") != std::string::npos) return 1;
  if (accept.find("application/json") != std::string::npos || accept.find("*/*") != std::string::npos ||
      accept.find("application/*") != std::string::npos)
    return 0;
  return -1;
}

const char* ReasonText(int status) {
  switch (status) {
    case 400:
      return "bad request";
    case 401:
      return "unauthorized";
    case 403:
      return "forbidden";
    case 404:
      return "not found";
    case 405:
      return "method not allowed";
    case 406:
      return "not acceptable";
    case 408:
      return "request timeout";
    case 409:
      return "conflict";
    case 411:
      return "length required";
    case 413:
      return "payload too large";
    case 414:
      return "URI too long";
    case 415:
      return "unsupported media type";
    case 416:
      return "range not satisfiable";
    case 422:
      return "unprocessable";
    case 431:
      return "request header fields too large";
    case 500:
      return "internal server error";
    case 503:
      return "service unavailable";
  }
  return "error";
}

}  // namespace

// ---------------------------------------------------------------------------------
// Request handling

struct Server::Impl {
  explicit Impl(Server* s) : server(s) {}
  Server* server;

  struct StreamState {
    std::vector<double> strokes_m;
    double time_s = 0;
    bool client_time = true;
    Clock::time_point last_use;
  };
  std::mutex streams_mutex;
  std::unordered_map<std::string, StreamState> streams;
  std::atomic<std::uint64_t> next_request{1};
  std::string request_prefix;

  std::shared_ptr<const Loaded> Current() const { return std::atomic_load(&server->current_); }

  static void Error(httplib::Response& res, int status, const std::string& message) {
    res.status = status;
    fmt::memory_buffer b;
    fmt::format_to(std::back_inserter(b), "{{\"error\":{{\"status\":{},\"reason\":\"{}\",\"message\":", status, ReasonText(status));
    AppendJsonString(&b, message);
    fmt::format_to(std::back_inserter(b), ",\"request_id\":\"{}\"}}}}", tl_request.id);
    res.set_content(b.data(), b.size(), "application/json");
  }

  // ---- safety checks on one interpolated answer
  void Evaluate(const Loaded& db, const QueryRequest& q, const interp::QueryResult& r, double now_s, Evaluated* e) {
    *e = Evaluated{};
    e->status = FromQueryStatus(r.status);
    e->message = r.message;
    if (!r.ok()) return;
    const SafetyLimits& lim = db.limits;
    const int na = static_cast<int>(r.strokes_m.size());
    // The range check: vectorised reductions first (a NaN or infinity makes the sum
    // non-finite); the strokes are walked one by one only if one may be out of range.
    const bool all_in_range = na > 0 && std::isfinite(r.strokes_m.sum()) && r.strokes_m.minCoeff() >= lim.stroke_min_m &&
                              r.strokes_m.maxCoeff() <= lim.stroke_max_m;
    if (!all_in_range)
      for (int a = 0; a < na; ++a) {
        const double s = r.strokes_m[a];
        if (!(s >= lim.stroke_min_m && s <= lim.stroke_max_m)) {
          if (e->out_of_range < 16) e->out_of_range_first.push_back(a);
          ++e->out_of_range;
        }
      }
    // The previous command: given, or the stream's.
    std::vector<double> prev_local;
    const std::vector<double>* prev = nullptr;
    double prev_t = 0, t = q.time_s.value_or(now_s);
    if (!q.previous_strokes_m.empty()) {
      prev = &q.previous_strokes_m;
      prev_t = *q.previous_time_s;
    } else if (!q.stream.empty()) {
      std::lock_guard<std::mutex> lock(streams_mutex);
      const auto it = streams.find(q.stream);
      if (it != streams.end() && static_cast<int>(it->second.strokes_m.size()) == na) {
        if (it->second.client_time != q.time_s.has_value()) {
          e->status = AnswerStatus::kInvalidInput;
          e->message = fmt::format("stream '{}' was started with {} times; give time_s {}", q.stream,
                                   it->second.client_time ? "client" : "server", it->second.client_time ? "in every command" : "in none");
          return;
        }
        prev_local = it->second.strokes_m;
        prev_t = it->second.time_s;
        prev = &prev_local;
      }
    }
    if (prev) {
      const double dt = t - prev_t;
      if (!(dt > 0)) {
        e->status = AnswerStatus::kInvalidInput;
        e->message = fmt::format("time_s {} is not later than the previous command's {}", t, prev_t);
        return;
      }
      double dmax = 0;
      for (int a = 0; a < na; ++a) {
        const double d = std::abs(r.strokes_m[a] - (*prev)[a]);
        if (d > dmax) dmax = d, e->max_speed_actuator = a;
      }
      e->has_speed = true;
      e->dt_s = dt;
      e->max_speed_m_per_s = dmax / dt;
      e->limit_m_per_s = q.slewing ? lim.speed_slewing_max_m_per_s : lim.speed_tracking_max_m_per_s;
      e->above_tracking = e->max_speed_m_per_s > lim.speed_tracking_max_m_per_s;
      e->above_slewing = e->max_speed_m_per_s > lim.speed_slewing_max_m_per_s;
    }
    const auto& ids = db.interp->header().actuator_ids;
    if (e->out_of_range > 0) {
      const int a = e->out_of_range_first[0];
      e->status = AnswerStatus::kStrokeOutOfRange;
      e->message = fmt::format("{} strokes outside [{}, {}] m (first: actuator {} '{}', {} m)", e->out_of_range, lim.stroke_min_m,
                               lim.stroke_max_m, a, ids[a], r.strokes_m[a]);
    } else if (e->has_speed && e->max_speed_m_per_s > e->limit_m_per_s) {
      e->status = AnswerStatus::kSpeedLimit;
      e->message = fmt::format("actuator {} '{}' would move at {} m/s, above the {} limit {} m/s", e->max_speed_actuator,
                               ids[e->max_speed_actuator], e->max_speed_m_per_s, q.slewing ? "slewing" : "tracking", e->limit_m_per_s);
    }
    if (e->status == AnswerStatus::kOk && !q.stream.empty() && server->options_.max_streams > 0) {
      std::lock_guard<std::mutex> lock(streams_mutex);
      auto it = streams.find(q.stream);
      if (it == streams.end()) {
        if (static_cast<int>(streams.size()) >= server->options_.max_streams) {
          // Reuse the least recently used entry (its node and stroke storage): no
          // allocation churn, so the table's memory stays put once it is full.
          auto oldest = std::min_element(streams.begin(), streams.end(),
                                         [](const auto& x, const auto& y) { return x.second.last_use < y.second.last_use; });
          auto node = streams.extract(oldest);
          node.key() = q.stream;
          it = streams.insert(std::move(node)).position;
        } else {
          it = streams.emplace(q.stream, StreamState{}).first;
        }
      }
      it->second.strokes_m.assign(r.strokes_m.data(), r.strokes_m.data() + na);
      it->second.time_s = t;
      it->second.client_time = q.time_s.has_value();
      it->second.last_use = Clock::now();
    }
  }

  // ---- JSON of one answer (without the database identity)
  static void AppendAnswer(fmt::memory_buffer* b, const Loaded& db, const QueryRequest& q, const interp::QueryResult& r,
                           const Evaluated& e) {
    auto out = std::back_inserter(*b);
    const bool ok = e.status == AnswerStatus::kOk;
    fmt::format_to(out, "{{\"status\":\"{}\",\"ok\":{},\"message\":", AnswerStatusName(e.status), ok);
    AppendJsonString(b, e.message);
    fmt::format_to(out, ",\"query\":{{\"azimuth_deg\":{},\"zenith_deg\":{},\"temperature_c\":{},\"method\":\"{}\"}}", q.azimuth_deg,
                   q.zenith_deg, q.temperature_c, interp::MethodName(q.method));
    fmt::format_to(out,
                   ",\"flags\":{{\"any_released\":{},\"any_failed\":{},\"rim_sliver\":{},\"stroke_out_of_range\":{},"
                   "\"speed_above_tracking\":{},\"speed_above_slewing\":{}}}",
                   r.any_released, r.any_failed, r.rim_sliver, e.out_of_range > 0, e.above_tracking, e.above_slewing);
    if (e.out_of_range > 0) {
      const auto& ids = db.interp->header().actuator_ids;
      fmt::format_to(out, ",\"out_of_range\":{{\"count\":{},\"first\":[", e.out_of_range);
      for (size_t k = 0; k < e.out_of_range_first.size(); ++k) {
        const int a = e.out_of_range_first[k];
        fmt::format_to(out, "{}{{\"index\":{},\"id\":", k ? "," : "", a);
        AppendJsonString(b, ids[a]);
        fmt::format_to(out, ",\"stroke_m\":{}}}", r.strokes_m[a]);
      }
      b->append(std::string_view("]}"));
    }
    if (e.has_speed)
      fmt::format_to(out,
                     ",\"speed\":{{\"max_m_per_s\":{},\"actuator_index\":{},\"dt_s\":{},\"motion\":\"{}\",\"limit_m_per_s\":{},"
                     "\"tracking_max_m_per_s\":{},\"slewing_max_m_per_s\":{}}}",
                     e.max_speed_m_per_s, e.max_speed_actuator, e.dt_s, q.slewing ? "slewing" : "tracking", e.limit_m_per_s,
                     db.limits.speed_tracking_max_m_per_s, db.limits.speed_slewing_max_m_per_s);
    if (q.weights && r.triangle >= 0) {
      fmt::format_to(out, ",\"triangle\":{},\"point_ids\":", r.triangle);
      AppendNumbers(b, r.point_ids.begin(), r.point_ids.end());
      b->append(std::string_view(",\"spatial_weights\":"));
      AppendNumbers(b, r.spatial_weights.begin(), r.spatial_weights.end());
      b->append(std::string_view(",\"temperature_weights\":"));
      AppendNumbers(b, r.temperature_weights.begin(), r.temperature_weights.end());
    }
    if (ok) {
      b->append(std::string_view(",\"strokes_m\":"));
      AppendNumbers(b, r.strokes_m.data(), r.strokes_m.data() + r.strokes_m.size());
    }
    b->push_back('}');
  }

  static std::string Flags(const interp::QueryResult& r, const Evaluated& e) {
    std::string f;
    auto add = [&](bool on, const char* name) {
      if (on) f += (f.empty() ? "" : ",") + std::string(name);
    };
    add(r.any_released, "any_released");
    add(r.any_failed, "any_failed");
    add(r.rim_sliver, "rim_sliver");
    add(e.out_of_range > 0, "stroke_out_of_range");
    add(e.above_tracking, "speed_above_tracking");
    add(e.above_slewing, "speed_above_slewing");
    return f.empty() ? "none" : f;
  }

  static void IdentityHeaders(httplib::Response& res, const Loaded& db) {
    const DatabaseIdentity& id = db.identity;
    res.set_header("X-Fastcal-Database", id.file);
    res.set_header("X-Fastcal-Model-Sha256", id.model_sha256);
    res.set_header("X-Fastcal-Layout-Sha256", id.layout_sha256);
    res.set_header("X-Fastcal-Created-Utc", id.created_utc);
    res.set_header("X-Fastcal-Generation", std::to_string(id.generation));
    res.set_header("X-Fastcal-Actuators", std::to_string(db.interp->num_actuators()));
  }

  bool CheckJsonBody(const httplib::Request& req, httplib::Response& res, json* body, bool allow_empty) {
    if (req.body.empty() && allow_empty) {
      *body = nullptr;
      return true;
    }
    const std::string ct = req.get_header_value("Content-Type");
    if (ct.rfind("application/json", 0) != 0) {
      Error(res, 415, fmt::format("Content-Type '{}' is not application/json", ct.substr(0, 64)));
      return false;
    }
    *body = json::parse(req.body, nullptr, false);
    if (body->is_discarded()) {
      Error(res, 400, "the body is not valid JSON (RFC 8259: no NaN, no Infinity, no trailing data)");
      return false;
    }
    return true;
  }

  // ---- handlers
  void HandleQuery(const httplib::Request& req, httplib::Response& res) {
    const int binary = Negotiate(req.get_header_value("Accept"));
    if (binary < 0) return Error(res, 406, "Accept names neither application/json nor application/octet-stream");
    const std::shared_ptr<const Loaded> db = Current();
    const double now_s = Seconds(server->started_, Clock::now());
    QueryRequest q;
    std::string why;
    if (req.method == "GET") {
      if (!ParseQueryParams(req.params, &q, &why)) return Error(res, 400, why);
    } else {
      json body;
      if (!CheckJsonBody(req, res, &body, false)) return;
      if (!ParseQuery(body, db->interp->num_actuators(), &q, &why)) return Error(res, 400, why);
    }
    thread_local interp::QueryResult r;
    db->interp->QueryAxisInto(geometry::AxisFromPointing(q.azimuth_deg, q.zenith_deg), q.temperature_c, q.method, &r);
    Evaluated e;
    Evaluate(*db, q, r, now_s, &e);
    server->metrics_.CountAnswer(e.status);
    if (e.status == AnswerStatus::kInvalidInput && r.ok()) return Error(res, 400, e.message);  // a stream / time error
    const bool ok = e.status == AnswerStatus::kOk;
    res.status = ok ? 200 : 422;
    IdentityHeaders(res, *db);
    res.set_header("X-Fastcal-Status", AnswerStatusName(e.status));
    res.set_header("X-Fastcal-Flags", Flags(r, e));
    if (binary && ok) {
      if (e.has_speed) res.set_header("X-Fastcal-Max-Speed-M-Per-S", fmt::format("{}", e.max_speed_m_per_s));
      if (q.weights && r.triangle >= 0) {
        res.set_header("X-Fastcal-Triangle", std::to_string(r.triangle));
        res.set_header("X-Fastcal-Point-Ids", fmt::format("{}", fmt::join(r.point_ids, ",")));
        res.set_header("X-Fastcal-Spatial-Weights", fmt::format("{}", fmt::join(r.spatial_weights, ",")));
        res.set_header("X-Fastcal-Temperature-Weights", fmt::format("{}", fmt::join(r.temperature_weights, ",")));
      }
      res.set_content(reinterpret_cast<const char*>(r.strokes_m.data()), sizeof(double) * r.strokes_m.size(), "application/octet-stream");
      return;
    }
    thread_local fmt::memory_buffer b;  // reused: no allocation of the ~50 kB answer per request
    b.clear();
    b.reserve(static_cast<size_t>(r.strokes_m.size()) * 24 + 1024);
    AppendAnswer(&b, *db, q, r, e);
    b.resize(b.size() - 1);  // reopen the object for the identity
    fmt::format_to(std::back_inserter(b), ",\"num_actuators\":{},\"database\":{},\"request_id\":\"{}\"}}", db->interp->num_actuators(),
                   db->identity_json, tl_request.id);
    res.set_content(b.data(), b.size(), "application/json");
  }

  void HandleBatch(const httplib::Request& req, httplib::Response& res) {
    const int binary = Negotiate(req.get_header_value("Accept"));
    if (binary < 0) return Error(res, 406, "Accept names neither application/json nor application/octet-stream");
    json body;
    if (!CheckJsonBody(req, res, &body, false)) return;
    BatchRequest batch;
    std::string why;
    if (!ParseBatch(body, server->options_.max_batch, &batch, &why)) return Error(res, 400, why);
    const std::shared_ptr<const Loaded> db = Current();  // one database for the whole batch
    const int na = db->interp->num_actuators();
    const size_t n = batch.queries.size();
    thread_local interp::QueryResult r;
    fmt::memory_buffer b;
    std::string bin, statuses, flags;
    if (binary)
      bin.resize(n * na * sizeof(double));
    else
      b.reserve(n * (static_cast<size_t>(na) * 24 + 512) + 1024);
    if (!binary) b.append(std::string_view("{\"results\":["));
    for (size_t k = 0; k < n; ++k) {
      if (Seconds(tl_request.start, Clock::now()) > server->options_.max_request_s)
        return Error(res, 503,
                     fmt::format("the batch took longer than max_request_s = {} s after {} of {} queries; send smaller batches",
                                 server->options_.max_request_s, k, n));
      const QueryRequest& q = batch.queries[k];
      db->interp->QueryAxisInto(geometry::AxisFromPointing(q.azimuth_deg, q.zenith_deg), q.temperature_c, q.method, &r);
      Evaluated e;
      Evaluate(*db, q, r, 0, &e);
      server->metrics_.CountAnswer(e.status);
      if (binary) {
        double* row = reinterpret_cast<double*>(bin.data()) + k * na;
        if (e.status == AnswerStatus::kOk)
          std::memcpy(row, r.strokes_m.data(), sizeof(double) * na);
        else
          std::fill(row, row + na, std::numeric_limits<double>::quiet_NaN());
        statuses += (k ? "," : "") + std::string(AnswerStatusName(e.status));
        flags += (k ? ";" : "") + Flags(r, e);
      } else {
        if (k) b.push_back(',');
        AppendAnswer(&b, *db, q, r, e);
      }
    }
    res.status = 200;
    IdentityHeaders(res, *db);
    res.set_header("X-Fastcal-Count", std::to_string(n));
    if (binary) {
      res.set_header("X-Fastcal-Status", statuses);
      res.set_header("X-Fastcal-Flags", flags);
      res.set_content(bin, "application/octet-stream");
      return;
    }
    fmt::format_to(std::back_inserter(b), "],\"count\":{},\"num_actuators\":{},\"database\":{},\"request_id\":\"{}\"}}", n, na,
                   db->identity_json, tl_request.id);
    res.set_content(b.data(), b.size(), "application/json");
  }

  static json LimitsJson(const SafetyLimits& l) {
    return {{"stroke_min_m", l.stroke_min_m},
            {"stroke_max_m", l.stroke_max_m},
            {"stroke_source", l.stroke_source},
            {"speed_tracking_max_m_per_s", l.speed_tracking_max_m_per_s},
            {"speed_slewing_max_m_per_s", l.speed_slewing_max_m_per_s},
            {"speed_source", l.speed_source}};
  }

  void HandleInfo(const httplib::Request&, httplib::Response& res) {
    const std::shared_ptr<const Loaded> db = Current();
    const auto& h = db->interp->header();
    const ServerOptions& o = server->options_;
    json j = {{"api", "v1"},
              {"database", json::parse(db->identity_json)},
              {"database_details",
               {{"software_version", h.software_version},
                {"finished_utc", h.finished_utc},
                {"loaded_utc", db->loaded_utc},
                {"num_actuators", db->interp->num_actuators()},
                {"num_points", h.layout.points.size()},
                {"num_triangles", h.layout.triangles.size()},
                {"temperatures_c", h.temperatures_c},
                {"failed_entries", db->failed_entries},
                {"paraboloid_convention", h.paraboloid_convention}}},
              {"limits", LimitsJson(db->limits)},
              {"service",
               {{"listen_address", o.listen_address},
                {"port", server->port_},
                {"token_required", !server->token_.empty()},
                {"reload_enabled", !o.db_dir.empty()},
                {"threads", o.threads},
                {"max_body_bytes", o.max_body_bytes},
                {"max_header_bytes", o.max_header_bytes},
                {"max_batch", o.max_batch},
                {"read_timeout_s", o.read_timeout_s},
                {"max_request_s", o.max_request_s},
                {"max_streams", o.max_streams},
                {"uptime_s", Seconds(server->started_, Clock::now())}}},
              {"last_reload",
               [&] {
                 std::lock_guard<std::mutex> lock(server->last_reload_mutex_);
                 return server->last_reload_;
               }()},
              {"actuator_ids", h.actuator_ids},
              {"request_id", tl_request.id}};
    res.set_content(j.dump(), "application/json");
  }

  void HandleReload(const httplib::Request& req, httplib::Response& res) {
    json body;
    if (!CheckJsonBody(req, res, &body, true)) return;
    ReloadRequest rr;
    std::string why;
    if (!ParseReload(body, &rr, &why)) return Error(res, 400, why);
    const ReloadSummary s = server->Reload(rr);
    if (!s.ok) return Error(res, s.http_status, s.message);
    json j = {{"ok", true},
              {"message", s.message},
              {"database", json::parse(Current()->identity_json)},
              {"open_s", s.open_s},
              {"verify_s", s.verify_s},
              {"total_s", s.total_s},
              {"request_id", tl_request.id}};
    res.set_content(j.dump(), "application/json");
  }

  // ---- around every request
  // The answer refuses a request whose rest was not read: close the connection after it.
  static void Refuse(httplib::Response& res) {
    if (!res.has_header("Connection")) res.set_header("Connection", "close");
    if (RequestGuard* g = CurrentRequestGuard()) g->close_after = true;
  }

  httplib::Server::HandlerResponse PreRouting(const httplib::Request& req, httplib::Response& res) {
    tl_request.active = true;
    tl_request.start = Clock::now();
    tl_request.route = RouteOf(req.path);
    const std::string given = req.get_header_value("X-Request-Id");
    tl_request.id = ValidRequestId(given) ? given : fmt::format("{}-{}", request_prefix, next_request.fetch_add(1));
    res.set_header("X-Request-Id", tl_request.id);
    // A refusal here comes before the body is read: the connection is closed after it
    // (Refuse), so that an unread body is never taken for the next request.
    const ServerOptions& o = server->options_;
    size_t header_bytes = 0;
    for (const auto& [k, v] : req.headers)
      if (k != "REMOTE_ADDR" && k != "REMOTE_PORT" && k != "LOCAL_ADDR" && k != "LOCAL_PORT") header_bytes += k.size() + v.size() + 4;
    if (header_bytes > o.max_header_bytes) {
      Refuse(res);
      Error(res, 431, fmt::format("the request's headers have {} bytes; the limit is {}", header_bytes, o.max_header_bytes));
      return httplib::Server::HandlerResponse::Handled;
    }
    // The body's framing: only a Content-Length (decimal, at most max_body_bytes), no
    // transfer or content coding (cpp-httplib would read chunked or compressed bodies
    // without a size limit).
    const bool takes_body = req.method == "POST" || req.method == "PUT" || req.method == "PATCH" || req.method == "DELETE";
    const size_t n_length = req.headers.count("Content-Length");
    const std::string length = req.get_header_value("Content-Length");
    const std::string coding = req.get_header_value("Content-Encoding");
    std::string refusal;
    int refusal_status = 0;
    if (req.has_header("Transfer-Encoding")) {
      refusal_status = 411;
      refusal = fmt::format("Transfer-Encoding '{}' is not accepted: send the body with a Content-Length",
                            req.get_header_value("Transfer-Encoding").substr(0, 32));
    } else if (n_length > 1) {
      refusal_status = 400;
      refusal = "more than one Content-Length header";
    } else if (n_length == 1 && (length.empty() || length.find_first_not_of("0123456789") != std::string::npos)) {
      refusal_status = 400;
      refusal = fmt::format("Content-Length '{}' is not a decimal number of bytes", length.substr(0, 32));
    } else if (n_length == 1 && (length.size() > 18 || std::stoull(length) > o.max_body_bytes)) {
      refusal_status = 413;
      refusal = fmt::format("the body of {} bytes exceeds max_body_bytes = {}", length.substr(0, 32), o.max_body_bytes);
    } else if (!coding.empty() && coding != "identity") {
      refusal_status = 415;
      refusal = fmt::format("Content-Encoding '{}' is not accepted: send the body uncompressed", coding.substr(0, 32));
    }
    if (!refusal_status && n_length == 0 && takes_body) {
      // RFC 9112 section 6.3: a request without Content-Length or Transfer-Encoding has
      // no body; cpp-httplib 0.11 would read one until the client closes. Saying so in
      // the headers it reads next makes it read none. (The Request is process_request's
      // own non-const object; the handler only sees it through a const reference.)
      const_cast<httplib::Request&>(req).headers.emplace("Content-Length", "0");
    }
    if (refusal_status) {
      Refuse(res);
      Error(res, refusal_status, refusal);
      return httplib::Server::HandlerResponse::Handled;
    }
    if (!server->token_.empty()) {
      const std::string auth = req.get_header_value("Authorization");
      const std::string prefix = "Bearer ";
      if (auth.rfind(prefix, 0) != 0 || !ConstantTimeEqual(auth.substr(prefix.size()), server->token_)) {
        res.set_header("WWW-Authenticate", "Bearer realm=\"fastcal\"");
        Refuse(res);
        Error(res, 401, auth.empty() ? "this server requires 'Authorization: Bearer <token>'" : "the bearer token is wrong");
        return httplib::Server::HandlerResponse::Handled;
      }
    }
    return httplib::Server::HandlerResponse::Unhandled;
  }

  httplib::Server::HandlerResponse OnError(const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
    if (!tl_request.active) {
      tl_request.id = fmt::format("{}-{}", request_prefix, next_request.fetch_add(1));
      res.set_header("X-Request-Id", tl_request.id);
    }
    std::string m = ReasonText(res.status);
    if (res.status == 404) m = fmt::format("no route {} {} (see GET /v1/info and docs/service.md)", req.method, req.path.substr(0, 128));
    if (res.status == 413) m = fmt::format("the body exceeds max_body_bytes = {}", server->options_.max_body_bytes);
    if (res.status == 414) m = "the request line exceeds 8192 bytes";
    if (res.status == 400) m = "malformed HTTP request";
    // httplib's own refusals (a broken request line or header, a body it could not
    // read): what follows on the connection cannot be trusted, so it is closed.
    if (res.status == 400 || res.status == 413 || res.status == 414) Refuse(res);
    // What the connection's stream stopped on (the request is partial: close after).
    if (RequestGuard* g = CurrentRequestGuard()) {
      const ServerOptions& o = server->options_;
      if (g->timed_out) {
        res.status = 408;
        m = fmt::format("the request was not received within read_timeout_s = {} s of its first byte ({} bytes of its head came)",
                        o.read_timeout_s, g->head_bytes);
      } else if (g->request_line_too_long) {
        res.status = 414;
        m = "the request line exceeds 8192 bytes";
      } else if (g->headers_too_large) {
        res.status = 431;
        m = fmt::format("the request's header lines exceed max_header_bytes = {}", o.max_header_bytes);
      } else if (g->control_byte) {
        res.status = 400;
        m = fmt::format("malformed HTTP request: a control byte in the request line or headers (after {} bytes)", g->head_bytes);
      } else if (g->peer_closed && res.status == 400) {
        m = fmt::format("the client closed its side before the whole request came (Content-Length '{}')",
                        req.get_header_value("Content-Length").substr(0, 32));
      }
      if (g->timed_out || g->request_line_too_long || g->headers_too_large || g->control_byte) Refuse(res);
    }
    Error(res, res.status, m);
    return httplib::Server::HandlerResponse::Handled;
  }

  void OnLogged(const httplib::Request& req, const httplib::Response& res) {
    const double s = tl_request.active ? Seconds(tl_request.start, Clock::now()) : 0;
    const Route route = tl_request.active ? tl_request.route : RouteOf(req.path);
    server->metrics_.CountRequest(route, res.status, s);
    const auto level = res.status >= 500 ? spdlog::level::err : res.status >= 400 ? spdlog::level::warn : spdlog::level::debug;
    if (spdlog::should_log(level)) {
      std::string why;
      if (res.status >= 400) {
        const json j = json::parse(res.body, nullptr, false);
        if (j.is_object() && j.contains("error"))
          why = j["error"].value("message", "");
        else if (j.is_object())
          why = j.value("status", "");
      }
      spdlog::log(level, "request_id={} remote={}:{} method={} path={} status={} duration_us={:.0f}{}{}", tl_request.id, req.remote_addr,
                  req.remote_port, req.method.substr(0, 16), req.path.substr(0, 128), res.status, s * 1e6,
                  why.empty() ? "" : " message=", why.empty() ? "" : json(why).dump(-1, ' ', false, json::error_handler_t::replace));
    }
    tl_request.active = false;
  }
};

// ---------------------------------------------------------------------------------
// Server

Server::Server(ServerOptions options) : options_(std::move(options)), started_(Clock::now()) {
  std::string why;
  if (!options_.Check(&why)) throw std::invalid_argument("service options: " + why);
  if (!options_.token_file.empty()) token_ = ReadToken(options_.token_file);
  if (!options_.db_dir.empty()) {
    std::error_code ec;
    if (!fs::is_directory(options_.db_dir, ec)) throw std::runtime_error(fmt::format("db_dir '{}' is not a directory", options_.db_dir));
  }
  double open_s = 0, verify_s = 0;
  try {
    std::atomic_store(&current_,
                      OpenVerified(options_.db_path, fs::path(options_.db_path).filename().string(), nullptr, false,
                                   options_.allow_failed_entries, options_.open_threads, options_.limits, 0, &open_s, &verify_s));
  } catch (const ReloadError& e) {
    throw std::runtime_error(fmt::format("cannot serve '{}': {}", options_.db_path, e.what()));
  }
  const auto db = std::atomic_load(&current_);
  spdlog::info(
      "opened '{}' ({} actuators, model '{}' {}, created {}) in {:.2f} s; stroke range [{}, {}] m ({}), speed limits {} / {} m/s ({})",
      options_.db_path, db->interp->num_actuators(), db->identity.model_name, db->identity.model_sha256.substr(0, 12),
      db->identity.created_utc, open_s + verify_s, db->limits.stroke_min_m, db->limits.stroke_max_m, db->limits.stroke_source,
      db->limits.speed_tracking_max_m_per_s, db->limits.speed_slewing_max_m_per_s, db->limits.speed_source);
  impl_ = std::make_unique<Impl>(this);
  std::random_device rd;
  impl_->request_prefix = fmt::format("{:08x}", rd());
  // The connection loop is ours (service/guarded_http.h): the time limit per request,
  // the bounded head, answers to half-closed clients, closes after refusals.
  GuardLimits limits;
  limits.request_timeout_s = options_.read_timeout_s;
  limits.write_timeout_s = options_.write_timeout_s;
  limits.keep_alive_timeout_s = options_.keep_alive_timeout_s;
  limits.keep_alive_max_count = static_cast<size_t>(options_.keep_alive_max_count);
  limits.max_header_bytes = options_.max_header_bytes;
  http_ = std::make_unique<GuardedHttpServer>(limits);
  httplib::Server& h = *http_;
  const int threads = options_.threads;
  h.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  h.set_tcp_nodelay(true);
  h.set_payload_max_length(options_.max_body_bytes);
  h.set_keep_alive_timeout(static_cast<time_t>(std::ceil(options_.keep_alive_timeout_s)));  // advertised in Keep-Alive headers
  // httplib sets these as SO_RCVTIMEO / SO_SNDTIMEO of accepted sockets (a backstop:
  // the stream waits with poll() against the request's deadline and the write timeout).
  const auto split = [](double s, time_t* sec, time_t* usec) {
    *sec = static_cast<time_t>(s);
    *usec = static_cast<time_t>((s - static_cast<double>(*sec)) * 1e6);
  };
  time_t sec = 0, usec = 0;
  split(options_.read_timeout_s, &sec, &usec);
  h.set_read_timeout(sec, usec);
  split(options_.write_timeout_s, &sec, &usec);
  h.set_write_timeout(sec, usec);
  h.set_keep_alive_max_count(options_.keep_alive_max_count);
  Impl* impl = impl_.get();
  h.set_pre_routing_handler([impl](const httplib::Request& req, httplib::Response& res) { return impl->PreRouting(req, res); });
  h.set_error_handler(httplib::Server::HandlerWithResponse(
      [impl](const httplib::Request& req, httplib::Response& res) { return impl->OnError(req, res); }));
  h.set_exception_handler([impl](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
    std::string m = "unknown exception";
    try {
      if (ep) std::rethrow_exception(ep);
    } catch (const std::exception& e) {
      m = e.what();
    } catch (...) {
    }
    spdlog::error("request_id={} internal error: {}", tl_request.id, m);
    Impl::Error(res, 500, "internal error: " + m);
  });
  h.set_logger([impl](const httplib::Request& req, const httplib::Response& res) { impl->OnLogged(req, res); });
  h.Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
    res.set_content(fmt::format("{{\"status\":\"live\",\"request_id\":\"{}\"}}", tl_request.id), "application/json");
  });
  h.Get("/readyz", [this](const httplib::Request&, httplib::Response& res) {
    const auto db = std::atomic_load(&current_);
    if (!db) return Impl::Error(res, 503, "no database is open");
    res.set_content(fmt::format("{{\"status\":\"ready\",\"database\":{},\"request_id\":\"{}\"}}", db->identity_json, tl_request.id),
                    "application/json");
  });
  h.Get("/v1/info", [impl](const httplib::Request& req, httplib::Response& res) { impl->HandleInfo(req, res); });
  h.Get("/v1/query", [impl](const httplib::Request& req, httplib::Response& res) { impl->HandleQuery(req, res); });
  h.Post("/v1/query", [impl](const httplib::Request& req, httplib::Response& res) { impl->HandleQuery(req, res); });
  h.Post("/v1/query/batch", [impl](const httplib::Request& req, httplib::Response& res) { impl->HandleBatch(req, res); });
  h.Post("/v1/reload", [impl](const httplib::Request& req, httplib::Response& res) { impl->HandleReload(req, res); });
  h.Get("/metrics", [this](const httplib::Request&, httplib::Response& res) {
    const auto db = std::atomic_load(&current_);
    std::string extra = fmt::format(
        "# HELP fastcal_database_generation Generation of the database in service (0 at start, +1 per reload).\n"
        "# TYPE fastcal_database_generation gauge\nfastcal_database_generation {}\n"
        "# HELP fastcal_database_info The database in service (value 1).\n# TYPE fastcal_database_info gauge\n"
        "fastcal_database_info{{file=\"{}\",model_sha256=\"{}\",layout_sha256=\"{}\",created_utc=\"{}\"}} 1\n"
        "# HELP fastcal_uptime_seconds Seconds since the server started.\n# TYPE fastcal_uptime_seconds gauge\nfastcal_uptime_seconds {}\n",
        db->identity.generation, db->identity.file, db->identity.model_sha256, db->identity.layout_sha256, db->identity.created_utc,
        Seconds(started_, Clock::now()));
    res.set_content(metrics_.PrometheusText(extra), "text/plain; version=0.0.4; charset=utf-8");
  });
}

Server::~Server() { Stop(); }

void Server::Start() {
  if (listen_thread_.joinable()) throw std::logic_error("Server::Start called twice");
  int listen_fd = -1;
  http_->set_socket_options([&listen_fd](int sock) {
    httplib::default_socket_options(sock);
    listen_fd = sock;
  });
  if (options_.port == 0) {
    port_ = http_->bind_to_any_port(options_.listen_address);
    if (port_ < 0) throw std::runtime_error(fmt::format("cannot bind {} (any port)", options_.listen_address));
  } else {
    if (!http_->bind_to_port(options_.listen_address, options_.port))
      throw std::runtime_error(
          fmt::format("cannot bind {}:{} (in use, or not an address of this host)", options_.listen_address, options_.port));
    port_ = options_.port;
  }
  // httplib listens with a backlog of 5: a burst of new connections would wait for SYN
  // retries. Raising it on the bound socket (Linux: listen() again) avoids that.
  if (listen_fd >= 0) ::listen(listen_fd, 1024);
  listen_thread_ = std::thread([this] { http_->listen_after_bind(); });
  spdlog::info("listening on http://{}:{} ({} workers{}{})", options_.listen_address, port_, options_.threads,
               token_.empty() ? "" : ", bearer token required", options_.db_dir.empty() ? ", reload disabled" : "");
}

bool Server::running() const { return http_ && http_->is_running(); }

void Server::Stop() {
  if (http_) http_->stop();
  if (listen_thread_.joinable()) listen_thread_.join();
  std::vector<std::thread> bg;
  {
    std::lock_guard<std::mutex> lock(background_mutex_);
    bg.swap(background_);
  }
  for (auto& t : bg) t.join();
}

DatabaseIdentity Server::identity() const { return std::atomic_load(&current_)->identity; }

ReloadSummary Server::Reload(const ReloadRequest& request) {
  std::unique_lock<std::mutex> lock(reload_mutex_, std::try_to_lock);
  if (!lock.owns_lock()) {
    ReloadSummary s;
    s.http_status = 409;
    s.message = "a reload is already running; try again when it is done";
    s.identity = identity();
    return s;
  }
  ReloadSummary s;
  // The open on its own thread at lower priority (nice +10, or SCHED_IDLE with
  // reload_sched_idle; inherited by the open's workers), so that the HTTP workers keep
  // the cores they need.
  std::thread t([&] {
    const pid_t tid = static_cast<pid_t>(syscall(SYS_gettid));
    sched_param idle{};
    if (!options_.reload_sched_idle || sched_setscheduler(tid, SCHED_IDLE, &idle) != 0) setpriority(PRIO_PROCESS, static_cast<id_t>(tid), 10);
    s = DoReload(request);
  });
  t.join();
  metrics_.CountReload(s.ok);
  {
    std::lock_guard<std::mutex> l(last_reload_mutex_);
    last_reload_ = util::UtcNow() + ": " + s.BriefReport();
  }
  if (s.ok)
    spdlog::info("{}", s.BriefReport());
  else
    spdlog::error("{}", s.BriefReport());
  return s;
}

void Server::ReloadInBackground(const ReloadRequest& request) {
  std::lock_guard<std::mutex> lock(background_mutex_);
  background_.emplace_back([this, request] { Reload(request); });
}

ReloadSummary Server::DoReload(const ReloadRequest& request) {
  const auto t0 = Clock::now();
  ReloadSummary s;
  std::shared_ptr<const Loaded> old = std::atomic_load(&current_);
  s.identity = old->identity;
  const std::string name = request.file.empty() ? old->identity.file : request.file;
  try {
    if (options_.db_dir.empty())
      throw ReloadError(403, "reload is disabled: the server was started without a database directory (--db-dir)");
    if (!IsPlainFileName(name))
      throw ReloadError(400, fmt::format("'{}' is not a plain file name inside the database directory", name.substr(0, 256)));
    std::error_code ec;
    const fs::path dir = fs::canonical(options_.db_dir, ec);
    if (ec) throw ReloadError(500, fmt::format("the database directory '{}' cannot be resolved: {}", options_.db_dir, ec.message()));
    const fs::path p = dir / name;
    if (!fs::exists(fs::symlink_status(p, ec))) throw ReloadError(404, fmt::format("no file '{}' in the database directory", name));
    const fs::path real = fs::canonical(p, ec);
    if (ec) throw ReloadError(404, fmt::format("'{}' cannot be resolved (a dangling link?): {}", name, ec.message()));
    if (real.parent_path() != dir) throw ReloadError(403, fmt::format("'{}' resolves outside the database directory; refused", name));
    if (!fs::is_regular_file(real, ec)) throw ReloadError(422, fmt::format("'{}' is not a regular file", name));
    const int generation = generation_.load() + 1;
    if (options_.on_reload_stage) options_.on_reload_stage("started");
    std::shared_ptr<const Loaded> fresh = OpenVerified(real.string(), name, old.get(), request.force, request.allow_failed,
                                                       options_.reload_threads, options_.limits, generation, &s.open_s, &s.verify_s);
    if (options_.on_reload_stage) options_.on_reload_stage("opened");
    generation_.store(generation);
    std::atomic_store(&current_, fresh);
    if (options_.on_reload_stage) options_.on_reload_stage("swapped");
    s.ok = true;
    s.http_status = 200;
    s.identity = fresh->identity;
    s.message = fmt::format("now serving '{}' (model '{}' {}, created {})", name, fresh->identity.model_name,
                            fresh->identity.model_sha256.substr(0, 12), fresh->identity.created_utc);
  } catch (const ReloadError& e) {
    s.http_status = e.http_status;
    s.message = e.what();
  } catch (const std::exception& e) {
    s.http_status = 500;
    s.message = e.what();
  }
  s.total_s = Seconds(t0, Clock::now());
  // Free the old tables here, not on the query thread that drops the last reference
  // (unmapping ~1 GB takes tens of ms): wait briefly for the queries in flight.
  if (s.ok) {
    const auto deadline = Clock::now() + std::chrono::seconds(10);
    while (old.use_count() > 1 && Clock::now() < deadline) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    const bool last = old.use_count() == 1;
    old.reset();  // frees the old tables unless a query still holds them (then that query's thread does)
    if (options_.on_reload_stage) options_.on_reload_stage(last ? "freed" : "released");
  }
  return s;
}

// ---------------------------------------------------------------------------------

void Serve(const ServerOptions& options) {
  // One malloc arena per thread (glibc shares 8 per core beyond that): a reload's open,
  // at low priority, then never holds an arena lock that an HTTP worker waits for.
  mallopt(M_ARENA_MAX, options.threads + 16);
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  sigset_t old;
  pthread_sigmask(SIG_BLOCK, &set, &old);
  struct Restore {
    sigset_t mask;
    ~Restore() { pthread_sigmask(SIG_SETMASK, &mask, nullptr); }
  } restore{old};
  Server server(options);
  server.Start();
  int not_running = 0;  // 200 ms ticks without a running accept loop
  for (;;) {
    const timespec wait{0, 200 * 1000 * 1000};
    siginfo_t info{};
    const int sig = sigtimedwait(&set, &info, &wait);
    if (sig == SIGHUP) {
      spdlog::info("SIGHUP: reloading '{}' from the database directory", server.identity().file);
      server.ReloadInBackground({});
    } else if (sig == SIGTERM || sig == SIGINT) {
      spdlog::info("{}: stopping (requests in flight finish)", sig == SIGTERM ? "SIGTERM" : "SIGINT");
      break;
    } else if (sig < 0) {
      // The accept loop ended on its own (socket error) for 5 s: stop too.
      not_running = server.running() ? 0 : not_running + 1;
      if (not_running > 25) throw std::runtime_error("the HTTP server stopped unexpectedly");
    }
  }
  server.Stop();
  spdlog::info("stopped");
}

}  // namespace fastcal::service
