// The stroke service on loopback (issue 14, docs/service.md), server and clients in one
// process (cpp-httplib clients, keep-alive, TCP_NODELAY), on a database given by --db
// (the full default one for the recorded figures; written first as the full-size
// synthetic database of benchmarks/synthetic_full_database.h if the file is missing).
// Prints every figure of issue 14's targets beside its target:
//  1. the round trip of one query, median and p99, JSON and binary answers, against the
//     in-process query of the same probes in the same run (interleaved: in-process,
//     then each client's JSON and binary, in rounds of 500 queries, so that a change of
//     the machine's load falls on all alike), with two clients: cpp-httplib's (which
//     sends a request's head and body in two sends and reads the answer 4 KiB at a
//     time, a poll() before each read) and a lean one (LeanClient below: one send per
//     request, the answer in one or two recv calls), and the context switches per
//     request of the client thread and of the server (getrusage);
//  2. the throughput with 2 and 8 client threads (closed loop), binary and JSON, per client kind;
//  3. a reload of the same file while 2 clients query at a steady rate (the controller
//     asks ~2 queries/s; --reload-rate per client, 0: as fast as they can): the reload's
//     time and the longest round trip during it, against the longest in a window of the
//     same length just before it.
//
// Usage: service_bench [--db PATH] [--queries N] [--seconds S] [--keep] [--sections LIST]
//                      [--reload-rate Q] [--workers N] [--clients LIST] [--connect PORT]
//                      [--answers LIST] [--probes cap|patch] [--reload-idle]
//   --reload-idle: the reload thread under SCHED_IDLE (ServerOptions::reload_sched_idle) instead of nice +10.
//   --sections: comma-separated of latency, throughput, reload (default all three).
//   --clients: comma-separated of httplib, lean (default both; the targets are judged
//     on the lean client's figures when it runs).
//   --answers: comma-separated of json, binary (default both).
//   --connect: no server of its own: the clients of sections 1 and 2 query the server
//     on 127.0.0.1:PORT (e.g. `fastcal serve` of another build, for old-vs-new runs and
//     for strace of the server alone); no in-process query, no reload.
//   --probes patch: probes inside the small test database of tests/service_make_test_db
//     (default cap: a path over the whole 40 deg cap, for the full database).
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
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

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

// A lean HTTP/1.1 client, as a controller written against docs/service.md would have:
// one blocking keep-alive socket (TCP_NODELAY), the request (head and body) in one
// send, the answer received into a buffer reused across requests (the head, then the
// rest of Content-Length; typically one recv call), a new connection after an answer
// with "Connection: close" (e.g. the server's keep-alive count reached). Handles only
// what this server sends (Content-Length framing, no chunked bodies).
class LeanClient {
 public:
  explicit LeanClient(int port) : port_(port) {}
  ~LeanClient() {
    if (fd_ >= 0) ::close(fd_);
  }
  struct Answer {
    int status = 0;
    size_t body_bytes = 0;
  };
  // POST path with a JSON body; binary: Accept application/octet-stream. status 0 on a
  // connection error (the connection is reopened by the next call).
  Answer Post(const char* path, const std::string& body, bool binary) {
    if (fd_ < 0 && !Connect()) return {};
    request_.clear();
    request_ += "POST ";
    request_ += path;
    request_ += " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n";
    request_ += binary ? "Accept: application/octet-stream\r\n" : "Accept: application/json\r\n";
    request_ += "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n";
    request_ += body;
    for (size_t off = 0; off < request_.size();) {
      const ssize_t n = ::send(fd_, request_.data() + off, request_.size() - off, MSG_NOSIGNAL);
      if (n <= 0) return Fail();
      off += static_cast<size_t>(n);
    }
    // The head.
    size_t have = 0, head_end = std::string::npos;
    if (buf_.size() < 65536) buf_.resize(65536);
    while (head_end == std::string::npos) {
      if (have == buf_.size()) return Fail();
      const ssize_t n = ::recv(fd_, buf_.data() + have, buf_.size() - have, 0);
      if (n <= 0) return Fail();
      have += static_cast<size_t>(n);
      const std::string_view v(buf_.data(), have);
      head_end = v.find("\r\n\r\n");
    }
    const std::string_view head(buf_.data(), head_end);
    Answer a;
    if (head.size() < 12 || head.substr(0, 9) != "HTTP/1.1 ") return Fail();
    a.status = std::atoi(buf_.data() + 9);
    size_t length = 0;
    bool close_after = false;  // the server ends the connection after this answer (keep-alive count reached, refusal)
    for (size_t at = head.find("\r\n"); at != std::string_view::npos; at = head.find("\r\n", at + 2)) {
      const std::string_view line = head.substr(at + 2, head.find("\r\n", at + 2) - at - 2);
      if (line.size() > 15 && strncasecmp(line.data(), "Content-Length:", 15) == 0) length = std::strtoull(line.data() + 15, nullptr, 10);
      if (line.size() >= 17 && strncasecmp(line.data(), "Connection: close", 17) == 0) close_after = true;
    }
    const size_t total = head_end + 4 + length;
    if (buf_.size() < total) buf_.resize(total);
    while (have < total) {
      const ssize_t n = ::recv(fd_, buf_.data() + have, total - have, 0);
      if (n <= 0) return Fail();
      have += static_cast<size_t>(n);
    }
    if (have != total) return Fail();  // more than one answer: not from a keep-alive request/answer pair
    a.body_bytes = length;
    if (close_after) Fail();  // the next request opens a new connection
    return a;
  }

 private:
  bool Connect() {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (fd_ < 0) return false;
    const int one = 1;
    ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port_));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      ::close(fd_);
      fd_ = -1;
      return false;
    }
    return true;
  }
  Answer Fail() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
    return {};
  }
  int port_;
  int fd_ = -1;
  std::string request_;
  std::vector<char> buf_;
};

// Context switches (voluntary + involuntary) of the calling thread, and of the whole process.
long ThreadSwitches() {
  rusage u{};
  getrusage(RUSAGE_THREAD, &u);
  return u.ru_nvcsw + u.ru_nivcsw;
}
long ProcessSwitches() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_nvcsw + u.ru_nivcsw;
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
  int queries = 5000, workers = 16, connect_port = 0;
  std::string client_kinds = "httplib,lean", answer_kinds = "json,binary";
  double seconds = 3, reload_rate = 500;
  bool keep = false, patch_probes = false, reload_idle = false;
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
    else if (!std::strcmp(argv[i], "--clients") && i + 1 < argc)
      client_kinds = argv[++i];
    else if (!std::strcmp(argv[i], "--answers") && i + 1 < argc)
      answer_kinds = argv[++i];
    else if (!std::strcmp(argv[i], "--probes") && i + 1 < argc)
      patch_probes = !std::strcmp(argv[++i], "patch");
    else if (!std::strcmp(argv[i], "--connect") && i + 1 < argc)
      connect_port = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--reload-idle"))
      reload_idle = true;
    else if (!std::strcmp(argv[i], "--keep"))
      keep = true;
    else {
      std::fprintf(stderr,
                   "usage: service_bench [--db PATH] [--queries N] [--seconds S] [--keep] [--sections latency,throughput,reload] "
                   "[--reload-rate Q] [--workers N] [--clients httplib,lean] [--answers json,binary] [--connect PORT] [--probes cap|patch] "
                   "[--reload-idle]\n");
      return 2;
    }
  }
  const bool use_httplib = client_kinds.find("httplib") != std::string::npos, use_lean = client_kinds.find("lean") != std::string::npos;
  const bool use_json = answer_kinds.find("json") != std::string::npos, use_binary = answer_kinds.find("binary") != std::string::npos;
  if (queries < 500 || seconds <= 0 || reload_rate < 0 || workers < 1 || (!use_httplib && !use_lean) || (!use_json && !use_binary) || connect_port < 0 ||
      connect_port > 65535) {
    std::fprintf(stderr,
                 "service_bench: --queries must be >= 500, --seconds > 0, --reload-rate >= 0, --workers >= 1, --clients must name "
                 "httplib or lean, --answers json or binary, --connect a port 1..65535\n");
    return 2;
  }
  auto has = [&](const char* s) { return sections.find(s) != std::string::npos; };
  spdlog::set_level(spdlog::level::warn);
  mallopt(M_ARENA_MAX, workers + 16);  // as service::Serve (fastcal serve) does
  std::printf("service_bench: CPU %s, %u hardware threads, load average %.2f at the start\n", CpuModel().c_str(),
              std::thread::hardware_concurrency(), bench::LoadAverage());
  bool wrote = false;
  if (!connect_port && !std::filesystem::exists(path)) {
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
  std::unique_ptr<service::Server> server_owned;
  std::unique_ptr<interp::Interpolator> direct;
  int port = connect_port;
  if (connect_port) {
    // A server of its own (e.g. `fastcal serve` of another build): clients only, no
    // in-process query, no reload.
    std::printf("clients only, of the server on 127.0.0.1:%d\n", connect_port);
  } else {
    auto t_open = Clock::now();
    server_owned = std::make_unique<service::Server>(o);
    server_owned->Start();
    port = server_owned->port();
    std::printf("database %s (%.0f MB); server opened it in %.2f s, listening on port %d (%d workers)\n", path.c_str(),
                std::filesystem::file_size(path) / 1048576.0, Us(t_open, Clock::now()) * 1e-6, port, o.threads);
    if (has("latency")) direct = interp::Interpolator::Open(path);
  }

  // Tracking-like probes: a slow path over the cap (as query_bench's tracking case), or
  // (--probes patch) inside the patch of the small test database of
  // tests/service_make_test_db (azimuth 28-32, zenith 13-17 deg, as service_instructions.sh).
  std::vector<Probe> probes(queries);
  for (int k = 0; k < queries; ++k) {
    Probe& p = probes[k];
    if (patch_probes) {
      const double f = (k % 1000) / 1000.0;
      p.az = 28.0 + 4.0 * f, p.zen = 13.0 + 4.0 * f, p.t = 10.0 + 10.0 * f;
    } else {
      p.zen = 2.0 + 36.0 * k / queries, p.az = 20.0 + 0.005 * k, p.t = 5.0 + 10.0 * k / queries;
    }
    p.body = json{{"azimuth_deg", p.az}, {"zenith_deg", p.zen}, {"temperature_c", p.t}}.dump();
  }
  // 1. Round trips against the in-process query, interleaved in rounds: per round the
  // in-process query, then each client kind with JSON and binary answers.
  if (has("latency")) {
    auto cj = MakeClient(port), cb = MakeClient(port);
    LeanClient lj(port), lb(port);
    const httplib::Headers hj, hb{{"Accept", "application/octet-stream"}};
    for (int k = 0; k < 200; ++k) {
      if (use_httplib && use_json) cj->Post("/v1/query", hj, probes[k].body, "application/json");
      if (use_httplib && use_binary) cb->Post("/v1/query", hb, probes[k].body, "application/json");
      if (use_lean && use_json) lj.Post("/v1/query", probes[k].body, false);
      if (use_lean && use_binary) lb.Post("/v1/query", probes[k].body, true);
    }
    // pass: 0 httplib JSON, 1 httplib binary, 2 lean JSON, 3 lean binary.
    const char* pass_name[4] = {"httplib client, JSON answer", "httplib client, binary answer", "lean client, JSON answer",
                                "lean client, binary answer"};
    std::vector<double> lat_direct, lat[4];
    long client_switches[4] = {}, other_switches[4] = {};
    int bad = 0;
    size_t bytes[4] = {};
    interp::QueryResult r;
    for (int r0 = 0; r0 < queries; r0 += 500) {
      const int r1 = std::min(queries, r0 + 500);
      if (direct)
        for (int k = r0; k < r1; ++k) {
          const auto t0 = Clock::now();
          direct->QueryAxisInto(geometry::AxisFromPointing(probes[k].az, probes[k].zen), probes[k].t, interp::Method::kImproved, &r);
          lat_direct.push_back(Us(t0, Clock::now()));
          bad += !r.ok();
        }
      for (int pass = 0; pass < 4; ++pass) {
        const bool binary = pass % 2 == 1;
        if ((pass < 2 && !use_httplib) || (pass >= 2 && !use_lean) || (binary && !use_binary) || (!binary && !use_json)) continue;
        const long s_thread = ThreadSwitches(), s_process = ProcessSwitches();
        for (int k = r0; k < r1; ++k) {
          const auto t0 = Clock::now();
          int status = 0;
          if (pass < 2) {
            auto a = (binary ? cb : cj)->Post("/v1/query", binary ? hb : hj, probes[k].body, "application/json");
            if (a) status = a->status, bytes[pass] = a->body.size();
          } else {
            const LeanClient::Answer a = (binary ? lb : lj).Post("/v1/query", probes[k].body, binary);
            status = a.status, bytes[pass] = a.body_bytes;
          }
          lat[pass].push_back(Us(t0, Clock::now()));
          bad += status != 200;
        }
        const long d_thread = ThreadSwitches() - s_thread;
        client_switches[pass] += d_thread;
        other_switches[pass] += ProcessSwitches() - s_process - d_thread;
      }
    }
    if (direct) {
      const Stats d = Summarise(lat_direct);
      std::printf("in-process query (same probes, same run):  median %7.1f us, p99 %7.1f us, max %8.1f us (%d queries)\n", d.median, d.p99,
                  d.max, queries);
    }
    Stats st[4];
    for (int pass = 0; pass < 4; ++pass) {
      if (lat[pass].empty()) continue;
      st[pass] = Summarise(lat[pass]);
      const double n = static_cast<double>(lat[pass].size());
      std::printf("round trip, %-30s (%6zu bytes): median %7.1f us, p99 %7.1f us, max %8.1f us; context switches per request: "
                  "client thread %.2f, %s %.2f\n",
                  pass_name[pass], bytes[pass], st[pass].median, st[pass].p99, st[pass].max, client_switches[pass] / n,
                  connect_port ? "rest of this process" : "server (rest of the process)", other_switches[pass] / n);
    }
    std::printf("(%d failed)\n", bad);
    // The targets are the service's: the lean client's figures where it ran (an
    // ordinary client sends a request in one segment), else httplib's.
    const int pj = use_lean ? 2 : 0, pb = use_lean ? 3 : 1;
    if (use_json) {
      std::printf("TARGET JSON round trip median <= 200 us (%s): %.1f us, %s\n", pass_name[pj], st[pj].median,
                  Verdict(st[pj].median <= 200));
      std::printf("TARGET JSON round trip p99 <= 1000 us (%s): %.1f us, %s\n", pass_name[pj], st[pj].p99, Verdict(st[pj].p99 <= 1000));
    }
    if (use_binary)
      std::printf("TARGET binary round trip median <= 100 us (%s): %.1f us, %s\n", pass_name[pb], st[pb].median,
                  Verdict(st[pb].median <= 100));
  }
  // 2. Throughput, closed loop.
  if (has("throughput"))
    for (const bool lean : {false, true}) {
      if ((lean && !use_lean) || (!lean && !use_httplib)) continue;
      for (const bool binary : {true, false})
        for (const int clients : {2, 8}) {
          if ((binary && !use_binary) || (!binary && !use_json)) continue;
          std::atomic<bool> stop{false};
          std::atomic<long> done{0}, bad{0};
          std::vector<std::thread> ts;
          for (int w = 0; w < clients; ++w)
            ts.emplace_back([&, w] {
              auto c = MakeClient(port);
              LeanClient l(port);
              httplib::Headers h;
              if (binary) h.emplace("Accept", "application/octet-stream");
              long n = 0;
              for (int k = w * 97; !stop; k = (k + 1) % queries, ++n) {
                if (lean) {
                  if (l.Post("/v1/query", probes[k].body, binary).status != 200) ++bad;
                } else {
                  auto r = c->Post("/v1/query", h, probes[k].body, "application/json");
                  if (!r || r->status != 200) ++bad;
                }
              }
              done += n;
            });
          const long s0 = ProcessSwitches();
          const auto t0 = Clock::now();
          std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
          stop = true;
          for (auto& t : ts) t.join();
          const double s = Us(t0, Clock::now()) * 1e-6, qps = done / s;
          const double sw = static_cast<double>(ProcessSwitches() - s0) / std::max<long>(1, done.load());
          std::printf("throughput, %s client, %d clients, %-6s: %8.0f queries/s (%ld in %.1f s, %ld failed; %.2f context switches per "
                      "request, %s)\n",
                      lean ? "lean" : "httplib", clients, binary ? "binary" : "JSON", qps, done.load(), s, bad.load(), sw,
                      connect_port ? "this process" : "server and clients");
          std::printf("TARGET throughput >= 10000 queries/s, %s client, %d clients, %s: %.0f, %s\n", lean ? "lean" : "httplib", clients,
                      binary ? "binary" : "JSON", qps, Verdict(qps >= 10000));
        }
    }
  // 3. A reload of the database while two clients query at a steady rate.
  if (has("reload") && server_owned) {
    service::Server& server = *server_owned;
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
  if (server_owned) server_owned->Stop();
  if (wrote && !keep) std::filesystem::remove(path);
  return 0;
}
