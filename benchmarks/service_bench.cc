// The stroke service on loopback (issue 14), on a full-size synthetic database
// (benchmarks/synthetic_full_database.h): the round trip of one query (median, p99)
// with JSON and binary answers against the in-process query in the same run; the
// throughput with 2 and 8 client threads; the time of a reload of the full database
// and the longest query during it (against the longest in as long a window before).
//
// Usage: service_bench [--db PATH] [--queries N] [--seconds S] [--keep]
//   --db: the database (written first if missing; removed at the end unless --keep).
#include "benchmarks/bench_util.h"
#include "benchmarks/synthetic_full_database.h"
#include "geometry/paraboloid.h"
#include "interp/interpolator.h"
#include "service/server.h"

#include <httplib.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

using namespace fastcal;
using Clock = std::chrono::steady_clock;
using nlohmann::json;

namespace {

struct Probe {
  double az, zen, t;
  std::string body;
};

double Us(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::micro>(b - a).count(); }

struct Stats {
  double median = 0, p99 = 0, max = 0;
};
Stats Summarise(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return {v[v.size() / 2], v[static_cast<size_t>(0.99 * (v.size() - 1))], v.back()};
}

std::unique_ptr<httplib::Client> MakeClient(int port) {
  auto c = std::make_unique<httplib::Client>("127.0.0.1", port);
  c->set_tcp_nodelay(true);
  c->set_keep_alive(true);
  c->set_read_timeout(30, 0);
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  std::string path = (std::filesystem::temp_directory_path() / "fastcal_service_bench.h5").string();
  int queries = 5000;
  double seconds = 3;
  bool keep = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--db") && i + 1 < argc)
      path = argv[++i];
    else if (!std::strcmp(argv[i], "--queries") && i + 1 < argc)
      queries = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--seconds") && i + 1 < argc)
      seconds = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--keep"))
      keep = true;
    else {
      std::fprintf(stderr, "usage: service_bench [--db PATH] [--queries N] [--seconds S] [--keep]\n");
      return 2;
    }
  }
  spdlog::set_level(spdlog::level::warn);
  std::printf("service_bench: load average %.2f, %u hardware threads\n", bench::LoadAverage(), std::thread::hardware_concurrency());
  if (!std::filesystem::exists(path)) {
    const auto t0 = Clock::now();
    bench::WriteFullSizeSyntheticDatabase(path);
    std::printf("wrote %s (%.0f MB) in %.1f s\n", path.c_str(), std::filesystem::file_size(path) / 1048576.0, Us(t0, Clock::now()) * 1e-6);
  }
  service::ServerOptions o;
  o.db_path = path;
  o.db_dir = std::filesystem::path(path).parent_path().string();
  o.port = 0;
  o.threads = 16;
  auto t_open = Clock::now();
  service::Server server(o);
  server.Start();
  std::printf("server: opened the database in %.2f s, listening on port %d (%d workers)\n", Us(t_open, Clock::now()) * 1e-6, server.port(),
              o.threads);
  const auto direct = interp::Interpolator::Open(path);

  // Tracking-like probes: a slow path over the cap (as query_bench's tracking case).
  std::vector<Probe> probes(queries);
  for (int k = 0; k < queries; ++k) {
    Probe& p = probes[k];
    p.zen = 2.0 + 36.0 * k / queries, p.az = 20.0 + 0.005 * k, p.t = 5.0 + 10.0 * k / queries;
    p.body = json{{"azimuth_deg", p.az}, {"zenith_deg", p.zen}, {"temperature_c", p.t}}.dump();
  }
  // 1. In-process.
  {
    interp::QueryResult r;
    std::vector<double> lat(queries);
    for (int k = 0; k < queries; ++k) {
      const auto t0 = Clock::now();
      direct->QueryAxisInto(geometry::AxisFromPointing(probes[k].az, probes[k].zen), probes[k].t, interp::Method::kImproved, &r);
      lat[k] = Us(t0, Clock::now());
    }
    const Stats s = Summarise(lat);
    std::printf("in-process query:            median %7.1f us, p99 %7.1f us, max %8.1f us (%d queries)\n", s.median, s.p99, s.max, queries);
  }
  // 2. Round trips, one client, keep-alive.
  for (const bool binary : {false, true}) {
    auto c = MakeClient(server.port());
    httplib::Headers h;
    if (binary) h.emplace("Accept", "application/octet-stream");
    for (int k = 0; k < 200; ++k) c->Post("/v1/query", h, probes[k].body, "application/json");  // warm-up
    std::vector<double> lat(queries);
    int bad = 0;
    size_t bytes = 0;
    for (int k = 0; k < queries; ++k) {
      const auto t0 = Clock::now();
      auto r = c->Post("/v1/query", h, probes[k].body, "application/json");
      lat[k] = Us(t0, Clock::now());
      bad += !r || r->status != 200;
      if (r) bytes = r->body.size();
    }
    const Stats s = Summarise(lat);
    std::printf("round trip, %-6s answers:   median %7.1f us, p99 %7.1f us, max %8.1f us (%d queries, %zu-byte body, %d failed)\n",
                binary ? "binary" : "JSON", s.median, s.p99, s.max, queries, bytes, bad);
  }
  // 3. Throughput.
  for (const bool binary : {true, false})
    for (const int clients : {2, 8}) {
      std::atomic<bool> stop{false};
      std::atomic<long> done{0}, bad{0};
      std::vector<std::thread> ts;
      for (int w = 0; w < clients; ++w)
        ts.emplace_back([&, w] {
          auto c = MakeClient(server.port());
          httplib::Headers h;
          if (binary) h.emplace("Accept", "application/octet-stream");
          long n = 0;
          for (int k = w * 97; !stop; k = (k + 1) % queries, ++n) {
            auto r = c->Post("/v1/query", h, probes[k].body, "application/json");
            if (!r || r->status != 200) ++bad;
          }
          done += n;
        });
      const auto t0 = Clock::now();
      std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
      stop = true;
      for (auto& t : ts) t.join();
      const double s = Us(t0, Clock::now()) * 1e-6;
      std::printf("throughput, %d clients, %-6s: %8.0f queries/s (%ld in %.1f s, %ld failed)\n", clients, binary ? "binary" : "JSON",
                  done / s, done.load(), s, bad.load());
    }
  // 4. Reload of the full database while two clients query: the longest query during
  // the reload against the longest in a window of the same length before it.
  {
    std::atomic<bool> stop{false};
    std::mutex m;
    std::vector<std::pair<Clock::time_point, double>> lat;  // (start, us)
    std::atomic<long> bad{0};
    std::vector<std::thread> ts;
    for (int w = 0; w < 2; ++w)
      ts.emplace_back([&, w] {
        auto c = MakeClient(server.port());
        httplib::Headers h{{"Accept", "application/octet-stream"}};
        std::vector<std::pair<Clock::time_point, double>> mine;
        for (int k = w * 131; !stop; k = (k + 1) % queries) {
          const auto t0 = Clock::now();
          auto r = c->Post("/v1/query", h, probes[k].body, "application/json");
          mine.emplace_back(t0, Us(t0, Clock::now()));
          if (!r || r->status != 200) ++bad;
        }
        std::lock_guard<std::mutex> l(m);
        lat.insert(lat.end(), mine.begin(), mine.end());
      });
    std::this_thread::sleep_for(std::chrono::seconds(3));
    auto admin = MakeClient(server.port());
    admin->set_read_timeout(300, 0);
    const auto r0 = Clock::now();
    auto r = admin->Post("/v1/reload", json{{"file", std::filesystem::path(path).filename().string()}}.dump(), "application/json");
    const auto r1 = Clock::now();
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    stop = true;
    for (auto& t : ts) t.join();
    const double reload_s = Us(r0, r1) * 1e-6;
    double during = 0, before = 0;
    long n_during = 0, n_before = 0;
    std::vector<double> during_lat;
    for (const auto& [t0, us] : lat) {
      if (t0 >= r0 && t0 <= r1)
        during = std::max(during, us), ++n_during, during_lat.push_back(us);
      else if (t0 < r0 && t0 >= r0 - (r1 - r0))
        before = std::max(before, us), ++n_before;
    }
    const Stats sd = during_lat.empty() ? Stats{} : Summarise(during_lat);
    std::printf("reload of the full database: HTTP %d in %.2f s (%s)\n", r ? r->status : 0, reload_s,
                r ? json::parse(r->body).value("message", r->body).c_str() : "no answer");
    if (r && r->status == 200) {
      const json j = json::parse(r->body);
      std::printf("  verify %.2f s, open %.2f s\n", j["verify_s"].get<double>(), j["open_s"].get<double>());
    }
    std::printf(
        "  queries during the reload (2 clients, binary): %ld, median %.1f us, p99 %.1f us, longest %.1f us; "
        "longest in the %.2f s before: %.1f us (%ld queries); %ld failed\n",
        n_during, sd.median, sd.p99, during, reload_s, before, n_before, bad.load());
  }
  std::printf("load average after: %.2f\n", bench::LoadAverage());
  server.Stop();
  if (!keep) std::filesystem::remove(path);
  return 0;
}
