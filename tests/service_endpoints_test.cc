// Every endpoint of the stroke service on loopback, against direct queries of the same
// database: strokes bit for bit (JSON's shortest round-trip numbers and the float64
// body), statuses, flags, weights, the identity, safety refusals, metrics, tokens.
#include "tests/service_test_util.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

namespace fastcal::service {
namespace {

using namespace fastcal::service::testing;
using nlohmann::json;

struct Fixture {
  TempDir dir{"svc_endpoints"};
  std::string path = WriteDb(dir.path, "a.h5");
  std::unique_ptr<interp::Interpolator> direct = interp::Interpolator::Open(path);
  std::vector<Probe> probes = ValidProbes(*direct, 32);
};

TEST(ServiceEndpoints, HealthReadyInfoAndMetrics) {
  Fixture f;
  Server server(TestOptions(f.path, f.dir.path.string()));
  server.Start();
  auto c = Client(server.port());
  auto h = c->Get("/healthz");
  ASSERT_TRUE(h);
  EXPECT_EQ(h->status, 200);
  EXPECT_EQ(json::parse(h->body)["status"], "live");
  EXPECT_FALSE(h->get_header_value("X-Request-Id").empty());
  auto r = c->Get("/readyz");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(json::parse(r->body)["database"]["file"], "a.h5");
  auto i = c->Get("/v1/info");
  ASSERT_TRUE(i);
  ASSERT_EQ(i->status, 200);
  const json info = json::parse(i->body);
  EXPECT_EQ(info["api"], "v1");
  EXPECT_EQ(info["database"]["model_sha256"], "sha-of-synthetic");
  EXPECT_EQ(info["database"]["created_utc"], "2024-01-01T00:00:00Z");
  EXPECT_EQ(info["database"]["generation"], 0);
  EXPECT_EQ(info["database_details"]["num_actuators"], 2226);
  EXPECT_EQ(info["actuator_ids"].size(), 2226u);
  EXPECT_EQ(info["actuator_ids"][5], "N5");
  // The synthetic database has no model text: the limits are the options' defaults, and say so.
  EXPECT_EQ(info["limits"]["stroke_source"], "options");
  EXPECT_EQ(info["limits"]["speed_source"], "options");
  EXPECT_DOUBLE_EQ(info["limits"]["speed_tracking_max_m_per_s"].get<double>(), 0.0008);
  EXPECT_DOUBLE_EQ(info["limits"]["speed_slewing_max_m_per_s"].get<double>(), 0.0016);
  EXPECT_TRUE(info["service"]["reload_enabled"].get<bool>());
  ASSERT_EQ(c->Post("/v1/query", QueryBody(f.probes[0].az, f.probes[0].zen, f.probes[0].t).dump(), "application/json")->status, 200);
  auto m = c->Get("/metrics");
  ASSERT_TRUE(m);
  EXPECT_EQ(m->status, 200);
  EXPECT_NE(m->get_header_value("Content-Type").find("text/plain"), std::string::npos);
  EXPECT_NE(m->body.find("fastcal_query_answers_total{status=\"ok\"} 1\n"), std::string::npos) << m->body;
  EXPECT_NE(m->body.find("fastcal_http_requests_total{route=\"query\",code=\"200\"} 1\n"), std::string::npos);
  EXPECT_NE(m->body.find("fastcal_query_duration_seconds_count{route=\"query\"} 1\n"), std::string::npos);
  EXPECT_NE(m->body.find("fastcal_database_generation 0\n"), std::string::npos);
  auto nf = c->Get("/v2/query");
  ASSERT_TRUE(nf);
  EXPECT_EQ(nf->status, 404);
  EXPECT_NE(json::parse(nf->body)["error"]["message"].get<std::string>().find("no route"), std::string::npos);
  server.Stop();
}

TEST(ServiceEndpoints, SingleQueryJsonBinaryAndGetEqualTheDirectQuery) {
  Fixture f;
  Server server(TestOptions(f.path));
  server.Start();
  auto c = Client(server.port());
  int checked = 0;
  for (int pi = 0; pi < 3; ++pi) {
    for (int pj = 0; pj < 3; ++pj) {
      for (const std::string method : {"improved", "initial", "edge-model"}) {
        const Probe& p = f.probes[3 * pi + pj];
        const double az = p.az, zen = p.zen, t = p.t;
        interp::Method m = interp::Method::kImproved;
        ASSERT_TRUE(interp::ParseMethod(method, &m));
        const interp::QueryResult d = f.direct->Query(az, zen, t, m);
        ASSERT_TRUE(d.ok()) << d.message;
        json body = QueryBody(az, zen, t, method);
        body["weights"] = true;
        auto j = c->Post("/v1/query", body.dump(), "application/json");
        ASSERT_TRUE(j);
        ASSERT_EQ(j->status, 200) << j->body;
        const json a = json::parse(j->body);
        EXPECT_EQ(a["status"], "ok");
        EXPECT_EQ(a["database"]["file"], "a.h5");
        EXPECT_EQ(a["triangle"], d.triangle);
        ASSERT_EQ(a["strokes_m"].size(), 2226u);
        for (int k = 0; k < 2226; ++k) ASSERT_EQ(a["strokes_m"][k].get<double>(), d.strokes_m[k]) << k;  // bit for bit
        for (int k = 0; k < 6; ++k) EXPECT_EQ(a["spatial_weights"][k].get<double>(), d.spatial_weights[k]);
        EXPECT_EQ(a["temperature_weights"].size(), d.temperature_weights.size());
        EXPECT_EQ(a["flags"]["rim_sliver"].get<bool>(), d.rim_sliver);
        httplib::Headers accept = {{"Accept", "application/octet-stream"}};
        auto b = c->Post("/v1/query", accept, body.dump(), "application/json");
        ASSERT_TRUE(b);
        ASSERT_EQ(b->status, 200);
        EXPECT_EQ(b->get_header_value("Content-Type"), "application/octet-stream");
        EXPECT_EQ(b->get_header_value("X-Fastcal-Status"), "ok");
        EXPECT_EQ(b->get_header_value("X-Fastcal-Model-Sha256"), "sha-of-synthetic");
        EXPECT_EQ(b->get_header_value("X-Fastcal-Triangle"), std::to_string(d.triangle));
        ASSERT_EQ(b->body.size(), 2226 * sizeof(double));
        EXPECT_EQ(std::memcmp(b->body.data(), d.strokes_m.data(), b->body.size()), 0);
        const std::string q = fmt::format("/v1/query?azimuth_deg={}&zenith_deg={}&temperature_c={}&method={}", az, zen, t, method);
        auto g = c->Get(q.c_str(), accept);
        ASSERT_TRUE(g);
        ASSERT_EQ(g->status, 200) << g->body;
        EXPECT_EQ(g->body, b->body);
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 27);
  // A refusal (apex outside the cap) is a 422 with the interpolator's reason, never strokes.
  auto out = c->Post("/v1/query", QueryBody(0, 60, 10).dump(), "application/json");
  ASSERT_TRUE(out);
  EXPECT_EQ(out->status, 422);
  const json o = json::parse(out->body);
  EXPECT_EQ(o["status"], "outside_cap");
  EXPECT_FALSE(o.contains("strokes_m"));
  auto hot = c->Post("/v1/query", QueryBody(f.probes[0].az, f.probes[0].zen, 45).dump(), "application/json");
  ASSERT_TRUE(hot);
  EXPECT_EQ(json::parse(hot->body)["status"], "temperature_out_of_range");
  // Content negotiation and media types.
  auto na =
      c->Post("/v1/query", {{"Accept", "text/html"}}, QueryBody(f.probes[0].az, f.probes[0].zen, f.probes[0].t).dump(), "application/json");
  ASSERT_TRUE(na);
  EXPECT_EQ(na->status, 406);
  auto ct = c->Post("/v1/query", QueryBody(f.probes[0].az, f.probes[0].zen, f.probes[0].t).dump(), "text/plain");
  ASSERT_TRUE(ct);
  EXPECT_EQ(ct->status, 415);
  server.Stop();
}

TEST(ServiceEndpoints, BatchJsonAndBinaryInOrderWithRefusedRows) {
  Fixture f;
  Server server(TestOptions(f.path));
  server.Start();
  auto c = Client(server.port());
  json items = json::array();
  std::vector<interp::QueryResult> want;
  for (int k = 0; k < 20; ++k) {
    const double az = f.probes[k].az, zen = k == 7 ? 80.0 : f.probes[k].zen, t = f.probes[k].t;
    items.push_back(QueryBody(az, zen, t));
    want.push_back(f.direct->Query(az, zen, t));
  }
  const std::string body = json{{"queries", items}}.dump();
  auto j = c->Post("/v1/query/batch", body, "application/json");
  ASSERT_TRUE(j);
  ASSERT_EQ(j->status, 200) << j->body;
  const json a = json::parse(j->body);
  ASSERT_EQ(a["results"].size(), 20u);
  EXPECT_EQ(a["count"], 20);
  EXPECT_EQ(a["database"]["file"], "a.h5");
  auto b = c->Post("/v1/query/batch", {{"Accept", "application/octet-stream"}}, body, "application/json");
  ASSERT_TRUE(b);
  ASSERT_EQ(b->status, 200);
  ASSERT_EQ(b->body.size(), 20 * 2226 * sizeof(double));
  const double* rows = reinterpret_cast<const double*>(b->body.data());
  const std::string statuses = b->get_header_value("X-Fastcal-Status");
  for (int k = 0; k < 20; ++k) {
    const json& rk = a["results"][k];
    if (want[k].ok()) {
      EXPECT_EQ(rk["status"], "ok");
      for (int s = 0; s < 2226; ++s) ASSERT_EQ(rk["strokes_m"][s].get<double>(), want[k].strokes_m[s]);
      EXPECT_EQ(std::memcmp(rows + k * 2226, want[k].strokes_m.data(), 2226 * sizeof(double)), 0);
    } else {
      EXPECT_NE(rk["status"], "ok");
      EXPECT_FALSE(rk.contains("strokes_m"));
      EXPECT_TRUE(std::isnan(rows[k * 2226]));
    }
  }
  EXPECT_FALSE(want[7].ok());
  EXPECT_EQ(statuses.substr(0, 3), "ok,");
  EXPECT_NE(statuses.find("outside_cap"), std::string::npos);
  // Batch length limit.
  json many = json::array();
  for (int k = 0; k < 257; ++k) many.push_back(QueryBody(0, 1, 10));
  auto big = c->Post("/v1/query/batch", json{{"queries", many}}.dump(), "application/json");
  ASSERT_TRUE(big);
  EXPECT_EQ(big->status, 400);
  EXPECT_NE(json::parse(big->body)["error"]["message"].get<std::string>().find("1 to 256"), std::string::npos);
  server.Stop();
}

TEST(ServiceEndpoints, StrokesOutsideTheModelsRangeAreNeverOk) {
  TempDir dir("svc_range");
  DbVariant v;
  v.model_text =
      "[actuator]\nstroke_min = { value = -50, unit = \"mm\", source = \"assumed\" }\n"
      "stroke_max = { value = 5, unit = \"cm\", source = \"assumed\" }\n"
      "speed_tracking_max = { value = 0.8, unit = \"mm/s\", source = \"published\" }\n"
      "speed_slewing_max = { value = 0.0016, unit = \"m/s\", source = \"published\" }\n";
  const std::string path = WriteDb(dir.path, "narrow.h5", v);
  const auto direct = interp::Interpolator::Open(path);
  Server server(TestOptions(path));
  server.Start();
  auto c = Client(server.port());
  const json info = json::parse(c->Get("/v1/info")->body);
  EXPECT_EQ(info["limits"]["stroke_source"], "model");
  EXPECT_EQ(info["limits"]["speed_source"], "model");
  EXPECT_DOUBLE_EQ(info["limits"]["stroke_min_m"].get<double>(), -0.05);
  EXPECT_DOUBLE_EQ(info["limits"]["speed_tracking_max_m_per_s"].get<double>(), 0.0008);
  int refused = 0, ok = 0;
  const std::vector<Probe> probes = ValidProbes(*direct, 30);
  for (int k = 0; k < 30; ++k) {
    const double az = probes[k].az, zen = probes[k].zen, t = probes[k].t;
    const interp::QueryResult d = direct->Query(az, zen, t);
    ASSERT_TRUE(d.ok());
    const bool inside = d.strokes_m.minCoeff() >= -0.05 && d.strokes_m.maxCoeff() <= 0.05;
    auto r = c->Post("/v1/query", QueryBody(az, zen, t).dump(), "application/json");
    ASSERT_TRUE(r);
    const json a = json::parse(r->body);
    if (inside) {
      EXPECT_EQ(r->status, 200);
      ++ok;
    } else {
      EXPECT_EQ(r->status, 422);
      EXPECT_EQ(a["status"], "stroke_out_of_range");
      EXPECT_TRUE(a["flags"]["stroke_out_of_range"].get<bool>());
      EXPECT_FALSE(a.contains("strokes_m"));
      const int first = a["out_of_range"]["first"][0]["index"];
      EXPECT_TRUE(d.strokes_m[first] < -0.05 || d.strokes_m[first] > 0.05);
      auto b = c->Post("/v1/query", {{"Accept", "application/octet-stream"}}, QueryBody(az, zen, t).dump(), "application/json");
      EXPECT_EQ(b->status, 422);  // the binary route refuses too, with a JSON body
      EXPECT_EQ(b->get_header_value("Content-Type"), "application/json");
      ++refused;
    }
  }
  EXPECT_GT(refused, 0);
  std::printf("%d refused as out of range, %d inside\n", refused, ok);
  server.Stop();
}

TEST(ServiceEndpoints, SpeedCheckWithAPreviousCommandAndWithAStream) {
  Fixture f;
  Server server(TestOptions(f.path));
  server.Start();
  auto c = Client(server.port());
  const Probe p0 = f.probes[0], p1 = f.probes[1];
  const interp::QueryResult d = f.direct->Query(p0.az, p0.zen, p0.t);
  ASSERT_TRUE(d.ok());
  // previous = strokes - 1 mm on actuator 3: over dt = 2 s that is 0.5 mm/s (< 0.8 tracking).
  std::vector<double> prev(d.strokes_m.data(), d.strokes_m.data() + 2226);
  prev[3] -= 0.001;
  json body = QueryBody(p0.az, p0.zen, p0.t);
  body["time_s"] = 102.0;
  body["previous"] = {{"strokes_m", prev}, {"time_s", 100.0}};
  auto r = c->Post("/v1/query", body.dump(), "application/json");
  ASSERT_EQ(r->status, 200) << r->body;
  json a = json::parse(r->body);
  EXPECT_NEAR(a["speed"]["max_m_per_s"].get<double>(), 0.0005, 1e-12);
  EXPECT_EQ(a["speed"]["actuator_index"], 3);
  // Over 1 s: 1 mm/s, above tracking (refused), below slewing (ok when slewing).
  body["time_s"] = 101.0;
  r = c->Post("/v1/query", body.dump(), "application/json");
  EXPECT_EQ(r->status, 422);
  a = json::parse(r->body);
  EXPECT_EQ(a["status"], "speed_limit");
  EXPECT_TRUE(a["flags"]["speed_above_tracking"].get<bool>());
  EXPECT_FALSE(a.contains("strokes_m"));
  body["motion"] = "slewing";
  r = c->Post("/v1/query", body.dump(), "application/json");
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_TRUE(json::parse(r->body)["flags"]["speed_above_tracking"].get<bool>());
  body["time_s"] = 100.5;  // 2 mm/s: above slewing too
  r = c->Post("/v1/query", body.dump(), "application/json");
  EXPECT_EQ(r->status, 422);
  EXPECT_TRUE(json::parse(r->body)["flags"]["speed_above_slewing"].get<bool>());
  body["time_s"] = 99.0;  // not after the previous command
  EXPECT_EQ(c->Post("/v1/query", body.dump(), "application/json")->status, 400);
  // A stream: the server keeps the last OK command. Step the apex slowly, then jump.
  json s = QueryBody(p0.az, p0.zen, p0.t);
  s["stream"] = "ctl-1";
  s["time_s"] = 0.0;
  EXPECT_EQ(c->Post("/v1/query", s.dump(), "application/json")->status, 200);  // first: no previous, no speed
  s["azimuth_deg"] = p0.az + 1e-4;
  s["time_s"] = 0.5;
  r = c->Post("/v1/query", s.dump(), "application/json");
  ASSERT_EQ(r->status, 200) << r->body;
  a = json::parse(r->body);
  const interp::QueryResult d2 = f.direct->Query(p0.az + 1e-4, p0.zen, p0.t);
  ASSERT_TRUE(d2.ok());
  double vmax = 0;
  for (int k = 0; k < 2226; ++k) vmax = std::max(vmax, std::abs(d2.strokes_m[k] - d.strokes_m[k]) / 0.5);
  EXPECT_DOUBLE_EQ(a["speed"]["max_m_per_s"].get<double>(), vmax);
  s["azimuth_deg"] = p1.az;  // a jump to another apex in 0.5 s: far above both limits
  s["zenith_deg"] = p1.zen;
  s["time_s"] = 1.0;
  r = c->Post("/v1/query", s.dump(), "application/json");
  EXPECT_EQ(r->status, 422);
  EXPECT_EQ(json::parse(r->body)["status"], "speed_limit");
  s.erase("time_s");  // mixing client and server times in one stream
  EXPECT_EQ(c->Post("/v1/query", s.dump(), "application/json")->status, 400);
  server.Stop();
}

TEST(ServiceEndpoints, TokenAndAddressRules) {
  Fixture f;
  ServerOptions o = TestOptions(f.path);
  std::string why;
  o.listen_address = "0.0.0.0";
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("token_file"), std::string::npos) << why;
  EXPECT_THROW(Server{o}, std::invalid_argument);
  o.listen_address = "192.168.1.10";
  EXPECT_FALSE(o.Check(&why));
  o.token_file = (f.dir.path / "token").string();
  EXPECT_TRUE(o.Check(&why)) << why;  // another address is allowed with a token (not bound here: loopback only)
  EXPECT_TRUE(IsLoopbackAddress("127.0.0.1"));
  EXPECT_TRUE(IsLoopbackAddress("127.8.0.1"));
  EXPECT_TRUE(IsLoopbackAddress("::1"));
  EXPECT_FALSE(IsLoopbackAddress("128.0.0.1"));
  { std::ofstream(o.token_file) << "short\n"; }
  o.listen_address = "127.0.0.1";
  EXPECT_THROW(Server{o}, std::runtime_error);  // a token under 16 characters
  { std::ofstream(o.token_file) << "s3cret-token-0123456789\n"; }
  Server server(o);
  server.Start();
  auto c = Client(server.port());
  for (const char* path : {"/healthz", "/readyz", "/v1/info", "/metrics"}) {
    auto r = c->Get(path);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 401) << path;
    EXPECT_EQ(r->get_header_value("WWW-Authenticate").substr(0, 6), "Bearer");
  }
  EXPECT_EQ(c->Post("/v1/query", QueryBody(f.probes[0].az, f.probes[0].zen, f.probes[0].t).dump(), "application/json")->status, 401);
  EXPECT_EQ(c->Post("/v1/query", {{"Authorization", "Bearer s3cret-token-0123456788"}},
                    QueryBody(f.probes[0].az, f.probes[0].zen, f.probes[0].t).dump(), "application/json")
                ->status,
            401);
  EXPECT_EQ(c->Post("/v1/query", {{"Authorization", "Basic s3cret-token-0123456789"}},
                    QueryBody(f.probes[0].az, f.probes[0].zen, f.probes[0].t).dump(), "application/json")
                ->status,
            401);
  c->set_bearer_token_auth("s3cret-token-0123456789");
  EXPECT_EQ(c->Get("/v1/info")->status, 200);
  EXPECT_EQ(c->Post("/v1/query", QueryBody(f.probes[0].az, f.probes[0].zen, f.probes[0].t).dump(), "application/json")->status, 200);
  server.Stop();
}

}  // namespace
}  // namespace fastcal::service
