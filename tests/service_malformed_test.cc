// Malformed requests (>= 1000, generated): bad JSON, wrong types, NaN and huge numbers,
// unknown fields, oversized and truncated bodies, broken HTTP, oversized headers, slow
// and stalled clients. Each gets a 4xx with a message, never a 2xx, a 5xx or a silent
// close, while valid queries interleaved with them keep succeeding with the right
// strokes.
#include "tests/service_test_util.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cstring>
#include <map>
#include <random>

namespace fastcal::service {
namespace {

using namespace fastcal::service::testing;
using nlohmann::json;

struct Tally {
  std::map<std::string, int> sent;  // per kind
  int total = 0;
};

TEST(ServiceMalformed, ThousandsOfBadRequestsGet4xxWhileValidQueriesSucceed) {
  TempDir dir("svc_malformed");
  const std::string path = WriteDb(dir.path, "a.h5");
  const auto direct = interp::Interpolator::Open(path);
  ServerOptions o = TestOptions(path);
  o.max_body_bytes = 64 * 1024;
  Server server(o);
  server.Start();
  auto c = Client(server.port());
  const Probe p0 = ValidProbes(*direct, 1)[0];
  const interp::QueryResult want = direct->Query(p0.az, p0.zen, p0.t);
  ASSERT_TRUE(want.ok());
  const std::string valid = QueryBody(p0.az, p0.zen, p0.t).dump();
  int valid_ok = 0, valid_sent = 0;
  auto check_valid = [&] {
    ++valid_sent;
    auto r = c->Post("/v1/query", {{"Accept", "application/octet-stream"}}, valid, "application/json");
    if (r && r->status == 200 && r->body.size() == 2226 * sizeof(double) &&
        std::memcmp(r->body.data(), want.strokes_m.data(), r->body.size()) == 0)
      ++valid_ok;
  };
  Tally tally;
  std::map<int, int> codes;
  auto expect = [&](const std::string& kind, const httplib::Result& r, std::initializer_list<int> allowed) {
    ++tally.sent[kind];
    ++tally.total;
    ASSERT_TRUE(r) << kind << ": no answer (" << httplib::to_string(r.error()) << ")";
    ++codes[r->status];
    bool in = false;
    for (int a : allowed) in = in || a == r->status;
    EXPECT_TRUE(in) << kind << ": HTTP " << r->status << " " << r->body.substr(0, 300);
    if (r->status >= 400) {
      const json e = json::parse(r->body, nullptr, false);
      EXPECT_TRUE(e.is_object() && !e["error"]["message"].get<std::string>().empty()) << kind << ": " << r->body.substr(0, 200);
    }
    if (tally.total % 10 == 0) check_valid();
  };
  std::mt19937 rng(2024);
  // 1. Truncated JSON bodies (every proper prefix of a valid query).
  for (size_t n = 0; n < valid.size(); ++n) expect("truncated json", c->Post("/v1/query", valid.substr(0, n), "application/json"), {400});
  // 2. A stray character inserted anywhere (a broken token, key, value or trailing data).
  for (int k = 0; k < 400; ++k) {
    std::string b = valid;
    b.insert(std::uniform_int_distribution<size_t>(0, b.size())(rng), 1, "x\"{}[],:"[k % 8]);
    expect("mutated json", c->Post("/v1/query", b, "application/json"), {400});
  }
  // 3. Wrong types and bad values of each field.
  const std::vector<json> bad_values = {"1", json::array({1}), json::object(), nullptr, true, 1e308, -1e308, 1e20, -721, 91, -1e-9};
  for (const char* field : {"azimuth_deg", "zenith_deg", "temperature_c"})
    for (int rep = 0; rep < 4; ++rep)
      for (const json& v : bad_values) {
        json b = json::parse(valid);
        if (std::string(field) == "azimuth_deg" && v.is_number() && std::abs(v.get<double>()) <= 720) continue;  // in range
        if (std::string(field) == "temperature_c" && v.is_number() && std::abs(v.get<double>()) <= 1000) continue;
        b[field] = v;
        expect("wrong type or value", c->Post("/v1/query", b.dump(), "application/json"), {400});
      }
  for (const json& v : bad_values) {
    json b = json::parse(valid);
    b["method"] = v;
    expect("wrong method", c->Post("/v1/query", b.dump(), "application/json"), {400});
    b = json::parse(valid);
    b["weights"] = v.is_boolean() ? json("yes") : v;
    expect("wrong weights", c->Post("/v1/query", b.dump(), "application/json"), {400});
  }
  // 4. NaN, Infinity and numbers beyond float64 (JSON has none of them).
  for (const char* lit : {"NaN", "nan", "Infinity", "-Infinity", "1e400", "-1e400", "0x10", "+1", ".5", "1.", "01"})
    for (const char* field : {"azimuth_deg", "zenith_deg", "temperature_c"}) {
      json b = json::parse(valid);
      b[field] = 12345.678;
      std::string text = b.dump();
      text.replace(text.find("12345.678"), 9, lit);
      expect("nan or huge", c->Post("/v1/query", text, "application/json"), {400});
    }
  // 5. Unknown fields, non-objects, bad batches, bad query strings, bad previous commands.
  for (int k = 0; k < 40; ++k) {
    json b = json::parse(valid);
    b["field_" + std::to_string(k)] = k;
    expect("unknown field", c->Post("/v1/query", b.dump(), "application/json"), {400});
  }
  for (const char* body : {"[]", "1", "\"q\"", "null", "true", "{}", ""})
    expect("not an object", c->Post("/v1/query", body, "application/json"), {400});
  for (const char* body : {R"({"queries": {}})", R"({"queries": [1]})", R"({"queries": []})", R"({"queries": [{"azimuth_deg": 1}]})",
                           R"({"queries": [{"azimuth_deg": 1, "zenith_deg": 1, "temperature_c": 1, "x": 1}]})", R"({"q": []})"})
    for (int rep = 0; rep < 5; ++rep) expect("bad batch", c->Post("/v1/query/batch", body, "application/json"), {400});
  for (const char* q :
       {"/v1/query", "/v1/query?azimuth_deg=1", "/v1/query?azimuth_deg=1&zenith_deg=2&temperature_c=x",
        "/v1/query?azimuth_deg=1&zenith_deg=2&temperature_c=1&foo=1", "/v1/query?azimuth_deg=inf&zenith_deg=2&temperature_c=1",
        "/v1/query?azimuth_deg=1&zenith_deg=2&temperature_c=1&weights=maybe"})
    for (int rep = 0; rep < 5; ++rep) expect("bad query string", c->Get(q), {400});
  for (int n : {0, 1, 2225, 2227}) {
    json b = json::parse(valid);
    b["time_s"] = 1.0;
    b["previous"] = {{"strokes_m", std::vector<double>(n, 0.0)}, {"time_s", 0.0}};
    expect("bad previous", c->Post("/v1/query", b.dump(), "application/json"), {400});
  }
  // 6. Media types, methods, routes.
  for (const char* ct : {"text/plain", "application/x-www-form-urlencoded", "application/octet-stream", "json"})
    for (int rep = 0; rep < 5; ++rep) expect("content type", c->Post("/v1/query", valid, ct), {415});
  for (int rep = 0; rep < 10; ++rep) expect("accept", c->Post("/v1/query", {{"Accept", "text/html"}}, valid, "application/json"), {406});
  for (const char* route : {"/v1/queries", "/v1", "/", "/v1/query/", "/v1/../v1/info", "/v1/info/x"})
    for (int rep = 0; rep < 3; ++rep) expect("unknown route", c->Get(route), {400, 404});
  for (int rep = 0; rep < 10; ++rep) expect("wrong method", c->Delete("/v1/query"), {404, 405});
  for (int rep = 0; rep < 10; ++rep) expect("wrong method", c->Put("/v1/info", valid, "application/json"), {400, 404, 405});
  // 7. Oversized bodies and headers.
  for (int rep = 0; rep < 10; ++rep) {
    std::string big = "{\"azimuth_deg\": 1, \"pad\": \"" + std::string(70 * 1024 + rep, 'p') + "\"}";
    expect("oversized body", c->Post("/v1/query", big, "application/json"), {413});
  }
  for (int rep = 0; rep < 10; ++rep) {
    httplib::Headers h;
    for (int k = 0; k < 40; ++k) h.emplace("X-Pad-" + std::to_string(k), std::string(300, 'h'));
    expect("oversized headers", c->Post("/v1/query", h, valid, "application/json"), {431});
  }
  c = Client(server.port());  // fresh connection after the closed ones
  // 8. Broken HTTP on raw sockets: every kind answered with its 4xx and a message
  // (service/guarded_http.h: half-closed clients are answered too).
  int raw_sent = 0, raw_4xx = 0;
  std::map<std::string, int> raw_codes;
  auto raw = [&](const std::string& kind, const std::string& bytes, int want, bool half_close = false) {
    const std::string got = RawExchange(server.port(), bytes, 3, 0, half_close);
    const int st = RawStatus(got);
    ++raw_sent;
    ++tally.total;
    raw_4xx += st >= 400 && st < 500;
    ++raw_codes[kind + " " + std::to_string(st)];
    EXPECT_EQ(st, want) << kind << ": " << got.substr(0, 300);
    const size_t body = got.find("\r\n\r\n");
    const json e = body == std::string::npos ? json() : json::parse(got.substr(body + 4), nullptr, false);
    EXPECT_TRUE(e.is_object() && e.contains("error") && !e["error"]["message"].get<std::string>().empty()) << kind << ": " << got;
    if (raw_sent % 5 == 0) check_valid();
  };
  const std::string head = "POST /v1/query HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n";
  for (int rep = 0; rep < 10; ++rep) {
    raw("garbage request line", "GARBAGE\r\n\r\n", 400);
    raw("method only", "GET\r\n\r\n", 400);
    raw("unknown version", "GET /v1/info HTTP/9.9\r\n\r\n", 400);
    raw("unknown method", "FOO /v1/info HTTP/1.1\r\nHost: x\r\n\r\n", 400);
    raw("non-numeric Content-Length", head + "Content-Length: abc\r\n\r\n" + valid, 400);
    raw("huge Content-Length", head + "Content-Length: 99999999999999999999\r\n\r\n" + valid, 413);
    // Truncated bodies of a client that then shuts its sending side: still answered.
    raw("body shorter than its length, half-closed", head + "Content-Length: " + std::to_string(valid.size() + 50) + "\r\n\r\n" + valid,
        400, true);
    raw("body cut, half-closed", head + "Content-Length: " + std::to_string(valid.size()) + "\r\n\r\n" + valid.substr(0, 10), 400, true);
    raw("URI too long", "GET /v1/query?" + std::string(9000, 'a') + " HTTP/1.1\r\nHost: x\r\n\r\n", 414);
    raw("header line without colon", head + "Content-Length: 5\r\nNo-Colon-Header\r\n\r\n{...}", 400);
    raw("NUL bytes", std::string(2000, '\0'), 400);
    raw("chunked body", head + "Transfer-Encoding: chunked\r\n\r\nZZ\r\n" + valid + "\r\n0\r\n\r\n", 411);
    raw("compressed body", head + "Content-Encoding: gzip\r\nContent-Length: " + std::to_string(valid.size()) + "\r\n\r\n" + valid, 415);
    raw("two Content-Lengths", head + "Content-Length: 5\r\nContent-Length: 6\r\n\r\n{...}", 400);
  }
  // 9. Slow clients: a request received within read_timeout_s (with a pause) is served;
  // a stalled one is cut at read_timeout_s with 408. Meanwhile other connections are served.
  {
    const std::string full = head + "Content-Length: " + std::to_string(valid.size()) + "\r\n\r\n" + valid;
    std::atomic<int> slow_ok{0};
    std::vector<std::thread> slow;
    for (int k = 0; k < 4; ++k) slow.emplace_back([&] { slow_ok += RawStatus(RawExchange(server.port(), full, 4, 0.4)) == 200; });
    std::vector<std::thread> stalled;
    std::atomic<int> stalled_cut{0};
    for (int k = 0; k < 3; ++k)
      stalled.emplace_back([&] {
        const auto t0 = std::chrono::steady_clock::now();
        const std::string got = RawExchange(server.port(), head + "Content-Length: 100\r\n\r\n{\"az", 4);
        const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        stalled_cut += RawStatus(got) == 408 && s < 3.5;  // cut at read_timeout_s = 1 s with 408
      });
    auto c2 = Client(server.port());
    int during = 0;
    for (int k = 0; k < 50; ++k) {
      auto r = c2->Post("/v1/query", valid, "application/json");
      during += r && r->status == 200;
    }
    for (auto& t : slow) t.join();
    for (auto& t : stalled) t.join();
    EXPECT_EQ(slow_ok.load(), 4);
    EXPECT_EQ(stalled_cut.load(), 3);
    EXPECT_EQ(during, 50);
    tally.total += 7;
  }
  for (int k = 0; k < 20; ++k) check_valid();
  std::printf("%d malformed requests (%d on raw sockets, %d answered 4xx); %d of %d valid queries ok\n", tally.total, raw_sent, raw_4xx,
              valid_ok, valid_sent);
  EXPECT_EQ(raw_4xx, raw_sent);
  for (const auto& [code, n] : codes) std::printf("  HTTP %d: %d\n", code, n);
  EXPECT_GE(tally.total, 1000);
  EXPECT_EQ(valid_ok, valid_sent);
  EXPECT_TRUE(server.running());
  server.Stop();
}

}  // namespace
}  // namespace fastcal::service
