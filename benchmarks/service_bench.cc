// The stroke service on loopback (issue 14, docs/service.md), server and clients in one
// process (cpp-httplib clients, keep-alive, TCP_NODELAY), on a database given by --db
// (the full default one for the recorded figures; written first as the full-size
// synthetic database of benchmarks/synthetic_full_database.h if the file is missing).
// Prints every figure of issue 14's targets beside its target:
//  1. the round trip of one query, median and p99, JSON and binary answers, against the
//     in-process query of the same probes in the same run (interleaved: in-process,
//     JSON, binary, in rounds of 500 queries, so that a change of the machine's load
//     falls on all three alike);
//  2. the throughput with 2 and 8 client threads (closed loop), binary and JSON;
//  3. a reload of the same file while 2 clients query at a steady rate (the controller
//     asks ~2 queries/s; --reload-rate per client, 0: as fast as they can): the reload's
//     time and the longest round trip during it, against the longest in a window of the
//     same length just before it.
//
// Usage: service_bench [--db PATH] [--queries N] [--seconds S] [--keep] [--sections LIST]
//                      [--reload-rate Q] [--workers N] [--reload-idle]
//   --reload-idle: the reload thread under SCHED_IDLE (ServerOptions::reload_sched_idle) instead of nice +10.
//   --sections: comma-separated of latency, throughput, reload (default all three).
//   A --db file that exists is never removed; one written by the bench is removed unless --keep.
#include "benchmarks/bench_util.h"
#include "benchmarks/synthetic_full_database.h"
#include "geometry/paraboloid.h"
#include "interp/interpolator.h"
#include "service/server.h"

#include <fmt/format.h>
#include <httplib.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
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
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  return {v[v.size() / 2], v[static_cast<size_t>(0.99 * (v.size() - 1))], v.back()};
}

std::unique_ptr<httplib::Client> MakeClient(int port) {
  auto c = std::make_unique<httplib::Client>("127.0.0.1", port);
  c->set_tcp_nodelay(true);
  c->set_keep_alive(true);
  c->set_read_timeout(300, 0);
  return c;
}

std::string CpuModel() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

const char* Verdict(bool met) { return met ? "met" : "NOT MET"; }

// The cumulative handler-time histogram of route "query" from /metrics: (le, count).
using Histogram = std::vector<std::pair<std::string, long>>;
Histogram HandlerHistogram(httplib::Client& c) {
  Histogram h;
  auto r = c.Get("/metrics");
  if (!r || r->status != 200) return h;
  const std::string key = "fastcal_query_duration_seconds_bucket{route=\"query\",le=\"";
  size_t at = 0;
  while ((at = r->body.find(key, at)) != std::string::npos) {
    const size_t q = r->body.find('"', at + key.size());
    const std::string le = r->body.substr(at + key.size(), q - at - key.size());
    h.emplace_back(le, std::atol(r->body.c_str() + r->body.find('}', q) + 2));
    at = q;
  }
  return h;
}
// Counts between two snapshots per bucket ("<= le: n"), the empty buckets left out.
std::string HistogramText(const Histogram& a, const Histogram& b) {
  if (a.size() != b.size() || a.empty()) return "(not available)";
  std::string out;
  long prev = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const long cum = b[i].second - a[i].second, n = cum - prev;
    prev = cum;
    if (n > 0) out += fmt::format("{}<= {} s: {}", out.empty() ? "" : ", ", a[i].first, n);
  }
  return out.empty() ? "(no queries)" : out;
}

}  // namespace

int main(int argc, char** argv) {
  std::string path = (std::filesystem::temp_directory_path() / "fastcal_service_bench.h5").string();
  int queries = 5000, workers = 16;
  double seconds = 3, reload_rate = 500;
  bool keep = false, reload_idle = false;
  std::string sections = "latency,throughput,reload";
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--db") && i + 1 < argc)
      path = argv[++i];
    else if (!std::strcmp(argv[i], "--queries") && i + 1 < argc)
      queries = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--seconds") && i + 1 < argc)
      seconds = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--sections") && i + 1 < argc)
      sections = argv[++i];
    else if (!std::strcmp(argv[i], "--reload-rate") && i + 1 < argc)
      reload_rate = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--workers") && i + 1 < argc)
      workers = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--reload-idle"))
      reload_idle = true;
    else if (!std::strcmp(argv[i], "--keep"))
      keep = true;
    else {
      std::fprintf(stderr,
                   "usage: service_bench [--db PATH] [--queries N] [--seconds S] [--keep] [--sections latency,throughput,reload] "
                   "[--reload-rate Q] [--workers N] [--reload-idle]\n");
      return 2;
    }
  }
  if (queries < 500 || seconds <= 0 || reload_rate < 0 || workers < 1) {
    std::fprintf(stderr, "service_bench: --queries must be >= 500, --seconds > 0, --reload-rate >= 0, --workers >= 1\n");
    return 2;
  }
  auto has = [&](const char* s) { return sections.find(s) != std::string::npos; };
  spdlog::set_level(spdlog::level::warn);
  mallopt(M_ARENA_MAX, workers + 16);  // as service::Serve (fastcal serve) does
  std::printf("service_bench: CPU %s, %u hardware threads, load average %.2f at the start\n", CpuModel().c_str(),
              std::thread::hardware_concurrency(), bench::LoadAverage());
  bool wrote = false;
  if (!std::filesystem::exists(path)) {
    const auto t0 = Clock::now();
    bench::WriteFullSizeSyntheticDatabase(path);
    wrote = true;
    std::printf("wrote %s (%.0f MB) in %.1f s\n", path.c_str(), std::filesystem::file_size(path) / 1048576.0, Us(t0, Clock::now()) * 1e-6);
  }
  service::ServerOptions o;
  o.db_path = path;
  o.db_dir = std::filesystem::path(path).parent_path().string();
  o.port = 0;
  o.threads = workers;
  o.reload_sched_idle = reload_idle;
  // The reload's stages, timestamped on the reload thread (split of the pauses below).
  std::mutex stage_mutex;
  std::vector<std::pair<std::string, Clock::time_point>> stages;
  o.on_reload_stage = [&](const std::string& stage) {
    std::lock_guard<std::mutex> l(stage_mutex);
    stages.emplace_back(stage, Clock::now());
  };
  auto t_open = Clock::now();
  service::Server server(o);
  server.Start();
  std::printf("database %s (%.0f MB); server opened it in %.2f s, listening on port %d (%d workers)\n", path.c_str(),
              std::filesystem::file_size(path) / 1048576.0, Us(t_open, Clock::now()) * 1e-6, server.port(), o.threads);
  const auto direct = has("latency") ? interp::Interpolator::Open(path) : nullptr;

  // Tracking-like probes: a slow path over the cap (as query_bench's tracking case).
  std::vector<Probe> probes(queries);
  for (int k = 0; k < queries; ++k) {
    Probe& p = probes[k];
    p.zen = 2.0 + 36.0 * k / queries, p.az = 20.0 + 0.005 * k, p.t = 5.0 + 10.0 * k / queries;
    p.body = json{{"azimuth_deg", p.az}, {"zenith_deg", p.zen}, {"temperature_c", p.t}}.dump();
  }
  // 1. Round trips against the in-process query, interleaved in rounds.
  if (has("latency")) {
    auto cj = MakeClient(server.port()), cb = MakeClient(server.port());
    const httplib::Headers hj, hb{{"Accept", "application/octet-stream"}};
    for (int k = 0; k < 200; ++k)
      cj->Post("/v1/query", hj, probes[k].body, "application/json"), cb->Post("/v1/query", hb, probes[k].body, "application/json");
    std::vector<double> lat_direct, lat_json, lat_bin;
    int bad = 0;
    size_t bytes_json = 0, bytes_bin = 0;
    interp::QueryResult r;
    for (int r0 = 0; r0 < queries; r0 += 500) {
      const int r1 = std::min(queries, r0 + 500);
      for (int k = r0; k < r1; ++k) {
        const auto t0 = Clock::now();
        direct->QueryAxisInto(geometry::AxisFromPointing(probes[k].az, probes[k].zen), probes[k].t, interp::Method::kImproved, &r);
        lat_direct.push_back(Us(t0, Clock::now()));
        bad += !r.ok();
      }
      for (int pass = 0; pass < 2; ++pass)
        for (int k = r0; k < r1; ++k) {
          const auto t0 = Clock::now();
          auto a = (pass ? cb : cj)->Post("/v1/query", pass ? hb : hj, probes[k].body, "application/json");
          (pass ? lat_bin : lat_json).push_back(Us(t0, Clock::now()));
          bad += !a || a->status != 200;
          if (a) (pass ? bytes_bin : bytes_json) = a->body.size();
        }
    }
    const Stats d = Summarise(lat_direct), j = Summarise(lat_json), b = Summarise(lat_bin);
    std::printf("in-process query (same probes, same run):  median %7.1f us, p99 %7.1f us, max %8.1f us (%d queries)\n", d.median, d.p99,
                d.max, queries);
    std::printf("round trip, JSON answer (%zu bytes):     median %7.1f us, p99 %7.1f us, max %8.1f us\n", bytes_json, j.median, j.p99,
                j.max);
    std::printf("round trip, binary answer (%zu bytes):   median %7.1f us, p99 %7.1f us, max %8.1f us (%d failed)\n", bytes_bin, b.median,
                b.p99, b.max, bad);
    std::printf("TARGET JSON round trip median <= 200 us: %.1f us, %s\n", j.median, Verdict(j.median <= 200));
    std::printf("TARGET JSON round trip p99 <= 1000 us: %.1f us, %s\n", j.p99, Verdict(j.p99 <= 1000));
    std::printf("TARGET binary round trip median <= 100 us: %.1f us, %s\n", b.median, Verdict(b.median <= 100));
  }
  // 2. Throughput, closed loop.
  if (has("throughput"))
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
        const double s = Us(t0, Clock::now()) * 1e-6, qps = done / s;
        std::printf("throughput, %d clients, %-6s: %8.0f queries/s (%ld in %.1f s, %ld failed)\n", clients, binary ? "binary" : "JSON", qps,
                    done.load(), s, bad.load());
        std::printf("TARGET throughput >= 10000 queries/s, %d clients, %s: %.0f, %s\n", clients, binary ? "binary" : "JSON", qps,
                    Verdict(qps >= 10000));
      }
  // 3. A reload of the database while two clients query at a steady rate.
  if (has("reload")) {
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
        auto next = Clock::now();
        const auto period = reload_rate > 0 ? std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / reload_rate))
                                            : Clock::duration::zero();
        for (int k = w * 131; !stop; k = (k + 1) % queries) {
          if (reload_rate > 0) {
            next += period;
            std::this_thread::sleep_until(next);
          }
          const auto t0 = Clock::now();
          auto r = c->Post("/v1/query", h, probes[k].body, "application/json");
          mine.emplace_back(t0, Us(t0, Clock::now()));
          if (!r || r->status != 200) ++bad;
        }
        std::lock_guard<std::mutex> l(m);
        lat.insert(lat.end(), mine.begin(), mine.end());
      });
    // The baseline window before the reload: at least 10 s (the reload's own length is
    // not known yet; the comparison below uses the last reload-length stretch of it).
    auto admin = MakeClient(server.port());
    std::this_thread::sleep_for(std::chrono::seconds(5));
    const Histogram h0 = HandlerHistogram(*admin);
    std::this_thread::sleep_for(std::chrono::seconds(5));
    const Histogram h1 = HandlerHistogram(*admin);
    const auto r0 = Clock::now();
    auto r = admin->Post("/v1/reload", json{{"file", std::filesystem::path(path).filename().string()}}.dump(), "application/json");
    const auto r1 = Clock::now();
    const Histogram h2 = HandlerHistogram(*admin);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    stop = true;
    for (auto& t : ts) t.join();
    const double reload_s = Us(r0, r1) * 1e-6;
    const auto window = std::min<Clock::duration>(r1 - r0, std::chrono::seconds(10));
    std::vector<double> during, before;
    long over_during = 0, over_before = 0;
    for (const auto& [t0, us] : lat) {
      if (t0 >= r0 && t0 <= r1)
        during.push_back(us), over_during += us > 5000;
      else if (t0 < r0 && t0 >= r0 - window)
        before.push_back(us), over_before += us > 5000;
    }
    const Stats sd = Summarise(during), sb = Summarise(before);
    std::printf("reload of the database: HTTP %d in %.2f s (%s)\n", r ? r->status : 0, reload_s,
                r ? json::parse(r->body).value("message", r->body).c_str() : "no answer");
    if (r && r->status == 200) {
      const json j = json::parse(r->body);
      std::printf("  verify %.2f s, open %.2f s (reload_threads %d, reload thread %s)\n", j["verify_s"].get<double>(), j["open_s"].get<double>(),
                  o.reload_threads, o.reload_sched_idle ? "SCHED_IDLE" : "nice +10");
    }
    std::printf("  2 clients at %s, binary answers, %ld failed\n",
                reload_rate > 0 ? fmt::format("{:.0f} queries/s each", reload_rate).c_str() : "full speed", bad.load());
    std::printf("  during the reload: %zu queries, median %.1f us, p99 %.1f us, longest %.1f us, %ld over 5 ms\n", during.size(), sd.median,
                sd.p99, sd.max, over_during);
    std::printf("  in the %.2f s before: %zu queries, median %.1f us, p99 %.1f us, longest %.1f us, %ld over 5 ms\n",
                std::chrono::duration<double>(window).count(), before.size(), sb.median, sb.p99, sb.max, over_before);
    // The longest round trip overlapping each stage of the reload (a query counts for
    // every stage its [start, end] overlaps).
    {
      std::vector<std::pair<std::string, Clock::time_point>> st;
      {
        std::lock_guard<std::mutex> l(stage_mutex);
        st = stages;
      }
      struct Window {
        const char* name;
        Clock::time_point a, b;
      };
      auto at = [&](const char* name, Clock::time_point fallback) {
        for (const auto& [n, t] : st)
          if (n == name && t >= r0) return t;
        return fallback;
      };
      const auto t_start = at("started", r0), t_opened = at("opened", r1), t_swapped = at("swapped", r1),
                 t_freed = std::min(at("freed", r1), at("released", r1));
      const Window windows[] = {{"checks + open + verify", r0, t_opened},
                                {"swap", t_opened, t_swapped},
                                {"wait + free of the old tables", t_swapped, t_freed},
                                {"reply", t_freed, r1}};
      std::printf("  (reload request to 'started' %.3f s)\n", Us(r0, t_start) * 1e-6);
      for (const Window& w : windows) {
        double longest = 0;
        long n = 0, over = 0;
        for (const auto& [t0, us] : lat) {
          const auto t1 = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double, std::micro>(us));
          if (t1 < w.a || t0 > w.b) continue;
          ++n, over += us > 5000, longest = std::max(longest, us);
        }
        std::printf("  stage %-30s %8.3f s: %6ld queries, longest %8.1f us, %ld over 5 ms\n", w.name, Us(w.a, w.b) * 1e-6, n, longest,
                    over);
      }
    }
    // The server's own handler time (its /metrics histogram) in the same windows: a round
    // trip much longer than every handler time waited outside the handler (scheduling,
    // the loopback, the client).
    std::printf("  server handler time of /v1/query, in the 5 s before it:  %s\n", HistogramText(h0, h1).c_str());
    std::printf("  server handler time of /v1/query, during the reload:      %s\n", HistogramText(h1, h2).c_str());
    std::printf("TARGET no query paused > 5 ms during a reload: longest %.2f ms (%ld over 5 ms; before it: longest %.2f ms), %s\n",
                sd.max / 1000, over_during, sb.max / 1000, Verdict(sd.max <= 5000));
  }
  std::printf("load average at the end: %.2f\n", bench::LoadAverage());
  server.Stop();
  if (wrote && !keep) std::filesystem::remove(path);
  return 0;
}
