// Hot reload of the stroke service: under load (client threads for ~10 s, two swaps,
// zero failures, every answer equal to a direct query of the database it names, the
// answers switching at one instant); refusals (corrupt, incomplete, foreign, another
// model, failed entries, traversal, symlink escape, missing, disabled) keep the old
// database serving; the resident memory stays flat over 10^5 queries.
#include "tests/service_test_util.h"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <cstring>
#include <mutex>
#include <random>

#include <malloc.h>
#include <signal.h>
#include <sys/wait.h>

namespace fastcal::service {
namespace {

using namespace fastcal::service::testing;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

TEST(ServiceReload, UnderLoadEveryAnswerComesFromExactlyOneDatabase) {
  TempDir dir("svc_reload_load");
  const std::string pa = WriteDb(dir.path, "a.h5");
  DbVariant vb;
  vb.stroke_offset_m = 1e-3;  // the "regenerated" database: every stroke 1 mm more
  vb.created_utc = "2024-01-02T00:00:00Z";
  const std::string pb = WriteDb(dir.path, "b.h5", vb);
  const auto da = interp::Interpolator::Open(pa), db = interp::Interpolator::Open(pb);
  const std::vector<Probe> probes = ValidProbes(*da, 64);
  std::vector<std::vector<double>> want_a, want_b;
  for (const Probe& p : probes) {
    const interp::QueryResult ra = da->Query(p.az, p.zen, p.t), rb = db->Query(p.az, p.zen, p.t);
    ASSERT_TRUE(ra.ok() && rb.ok()) << ra.message;
    want_a.emplace_back(ra.strokes_m.data(), ra.strokes_m.data() + 2226);
    want_b.emplace_back(rb.strokes_m.data(), rb.strokes_m.data() + 2226);
    ASSERT_NE(want_a.back(), want_b.back());
  }
  Server server(TestOptions(pa, dir.path.string()));
  server.Start();
  struct Answer {
    Clock::time_point sent, received;
    int generation;
  };
  std::atomic<bool> stop{false};
  std::atomic<int> failures{0}, mismatches{0};
  std::mutex m;
  std::vector<std::vector<Answer>> answers(4);
  std::vector<std::thread> clients;
  for (int w = 0; w < 4; ++w)
    clients.emplace_back([&, w] {
      auto c = Client(server.port());
      std::mt19937 rng(100 + w);
      int last_generation = 0;
      while (!stop) {
        const int k = std::uniform_int_distribution<int>(0, static_cast<int>(probes.size()) - 1)(rng);
        const bool binary = (rng() & 1) != 0;
        const std::string body = QueryBody(probes[k].az, probes[k].zen, probes[k].t).dump();
        const Clock::time_point sent = Clock::now();
        auto r = binary ? c->Post("/v1/query", {{"Accept", "application/octet-stream"}}, body, "application/json")
                        : c->Post("/v1/query", body, "application/json");
        const Clock::time_point received = Clock::now();
        if (!r || r->status != 200) {
          ++failures;
          continue;
        }
        std::vector<double> got(2226);
        int generation = -1;
        if (binary) {
          generation = std::stoi(r->get_header_value("X-Fastcal-Generation"));
          if (r->body.size() != got.size() * sizeof(double)) {
            ++failures;
            continue;
          }
          std::memcpy(got.data(), r->body.data(), r->body.size());
        } else {
          const json a = json::parse(r->body);
          generation = a["database"]["generation"];
          got = a["strokes_m"].get<std::vector<double>>();
        }
        // Generations 0 and 2 are a.h5, 1 is b.h5: the strokes must be that database's, bit for bit.
        const auto& want = generation == 1 ? want_b[k] : want_a[k];
        if (got != want || generation < last_generation) ++mismatches;
        last_generation = generation;
        answers[w].push_back({sent, received, generation});
      }
    });
  auto admin = Client(server.port(), 60);
  std::this_thread::sleep_for(std::chrono::seconds(3));
  auto r1 = admin->Post("/v1/reload", json{{"file", "b.h5"}}.dump(), "application/json");
  ASSERT_TRUE(r1);
  EXPECT_EQ(r1->status, 200) << r1->body;
  std::this_thread::sleep_for(std::chrono::seconds(3));
  auto r2 = admin->Post("/v1/reload", json{{"file", "a.h5"}}.dump(), "application/json");
  ASSERT_TRUE(r2);
  EXPECT_EQ(r2->status, 200) << r2->body;
  std::this_thread::sleep_for(std::chrono::seconds(4));
  stop = true;
  for (auto& t : clients) t.join();
  size_t total = 0;
  std::array<size_t, 3> per_generation{};
  for (int boundary = 1; boundary <= 2; ++boundary) {
    Clock::time_point last_old_sent = Clock::time_point::min(), first_new_received = Clock::time_point::max();
    for (const auto& list : answers)
      for (const Answer& a : list) {
        if (a.generation < boundary)
          last_old_sent = std::max(last_old_sent, a.sent);
        else
          first_new_received = std::min(first_new_received, a.received);
      }
    // No request sent after any client had an answer of the new database got the old one.
    EXPECT_LT(last_old_sent, first_new_received) << "boundary " << boundary;
  }
  for (const auto& list : answers)
    for (const Answer& a : list) ++total, ++per_generation[std::clamp(a.generation, 0, 2)];
  std::printf("%zu answers in ~10 s on 4 clients (a: %zu, b: %zu, a again: %zu), %d failed, %d mismatched\n", total, per_generation[0],
              per_generation[1], per_generation[2], failures.load(), mismatches.load());
  std::printf("reloads: %s | %s\n", json::parse(r1->body)["message"].get<std::string>().c_str(),
              json::parse(r2->body)["message"].get<std::string>().c_str());
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(mismatches.load(), 0);
  EXPECT_GT(per_generation[0], 100u);
  EXPECT_GT(per_generation[1], 100u);
  EXPECT_GT(per_generation[2], 100u);
  server.Stop();
}

TEST(ServiceReload, RefusedReloadsKeepTheOldDatabaseServing) {
  TempDir dir("svc_reload_refused");
  TempDir outside("svc_reload_outside");
  const std::string pa = WriteDb(dir.path, "a.h5");
  const auto da = interp::Interpolator::Open(pa);
  const Probe p0 = ValidProbes(*da, 1)[0];
  const interp::QueryResult want = da->Query(p0.az, p0.zen, p0.t);
  ASSERT_TRUE(want.ok());
  // The bad candidates.
  {
    std::ifstream in(pa, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(dir.path / "truncated.h5", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
    std::ofstream(dir.path / "garbage.h5", std::ios::binary) << std::string(4096, 'g');
  }
  DbVariant incomplete, foreign, other_model, failed;
  incomplete.drop_one_entry = true;
  foreign.foreign_ids = true;
  other_model.model_name = "another model";
  failed.fail_t = 1, failed.fail_p = 2;
  WriteDb(dir.path, "incomplete.h5", incomplete);
  WriteDb(dir.path, "foreign.h5", foreign);
  WriteDb(dir.path, "other_model.h5", other_model);
  WriteDb(dir.path, "failed.h5", failed);
  const std::string secret = WriteDb(outside.path, "secret.h5");
  fs::create_symlink(secret, dir.path / "escape.h5");
  fs::create_symlink(dir.path / "a.h5", dir.path / "inside_link.h5");
  fs::create_directories(dir.path / "sub");
  Server server(TestOptions(pa, dir.path.string()));
  server.Start();
  auto c = Client(server.port(), 30);
  auto still_serving = [&](int generation) {
    auto r = c->Post("/v1/query", {{"Accept", "application/octet-stream"}}, QueryBody(p0.az, p0.zen, p0.t).dump(), "application/json");
    return r && r->status == 200 && r->get_header_value("X-Fastcal-Generation") == std::to_string(generation) &&
           std::memcmp(r->body.data(), want.strokes_m.data(), 2226 * sizeof(double)) == 0;
  };
  struct Case {
    json body;
    int status;
    std::string says;
  };
  const std::vector<Case> cases = {
      {{{"file", "truncated.h5"}}, 422, "truncated.h5"},
      {{{"file", "garbage.h5"}}, 422, "garbage.h5"},
      {{{"file", "incomplete.h5"}}, 422, "incomplete"},
      {{{"file", "foreign.h5"}}, 422, "foreign"},
      {{{"file", "other_model.h5"}}, 422, "another model"},
      {{{"file", "failed.h5"}}, 422, "failed entries"},
      {{{"file", "escape.h5"}}, 403, "outside the database directory"},
      {{{"file", "../svc_reload_outside_" + std::to_string(::getpid()) + "/secret.h5"}}, 400, "plain file name"},
      {{{"file", "missing.h5"}}, 404, "no file"},
      {{{"file", "sub"}}, 422, "not a regular file"},
      {{{"file", 7}}, 400, "must be a string"},
      {{{"file", "a.h5"}, {"forse", true}}, 400, "unknown field"},
  };
  for (const Case& k : cases) {
    auto r = c->Post("/v1/reload", k.body.dump(), "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, k.status) << k.body.dump() << " -> " << r->body;
    const std::string message = json::parse(r->body)["error"]["message"];
    EXPECT_NE(message.find(k.says), std::string::npos) << k.body.dump() << " -> " << message;
    EXPECT_TRUE(still_serving(0)) << "after " << k.body.dump();
  }
  // Forced and allowed: accepted; a link inside the directory is fine; an empty body
  // reloads the current file's name.
  int generation = 0;
  for (const json& body :
       {json{{"file", "other_model.h5"}, {"force", true}}, json{{"file", "a.h5"}, {"force", true}}, json{{"file", "inside_link.h5"}}}) {
    auto r = c->Post("/v1/reload", body.dump(), "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << body.dump() << " -> " << r->body;
    EXPECT_EQ(json::parse(r->body)["database"]["generation"], ++generation);
  }
  auto f = c->Post("/v1/reload", json{{"file", "failed.h5"}, {"allow_failed", true}, {"force", false}}.dump(), "application/json");
  EXPECT_EQ(f->status, 200) << f->body;
  ++generation;
  auto refused_same = c->Post("/v1/reload", "", "application/json");  // no body: the current name, without allow_failed
  EXPECT_EQ(refused_same->status, 422);
  auto same = c->Post("/v1/reload", json{{"allow_failed", true}}.dump(), "application/json");
  EXPECT_EQ(same->status, 200) << same->body;
  EXPECT_EQ(json::parse(same->body)["database"]["file"], "failed.h5");
  auto back = c->Post("/v1/reload", json{{"file", "a.h5"}}.dump(), "application/json");
  EXPECT_EQ(back->status, 200);
  EXPECT_TRUE(still_serving(generation + 2));
  const json info = json::parse(c->Get("/v1/info")->body);
  EXPECT_NE(info["last_reload"].get<std::string>().find("done"), std::string::npos);
  EXPECT_NE(c->Get("/metrics")->body.find("fastcal_reloads_total{result=\"failed\"} 10"), std::string::npos);
  server.Stop();
  // A server without a database directory refuses every reload.
  Server locked(TestOptions(pa));
  locked.Start();
  auto lc = Client(locked.port());
  auto r = lc->Post("/v1/reload", json{{"file", "a.h5"}}.dump(), "application/json");
  EXPECT_EQ(r->status, 403);
  EXPECT_NE(r->body.find("disabled"), std::string::npos);
  locked.Stop();
}

// The server runs in a child process (forked before any thread exists), so that its
// resident memory is measured alone, without the clients'.
TEST(ServiceReload, ResidentMemoryIsStableOverAHundredThousandQueries) {
  TempDir dir("svc_memory");
  const std::string pa = WriteDb(dir.path, "a.h5");
  const std::vector<Probe> probes = ValidProbes(*interp::Interpolator::Open(pa), 256);  // the open's workers are joined
  int port_pipe[2], trim_pipe[2];
  ASSERT_EQ(::pipe(port_pipe), 0);
  ASSERT_EQ(::pipe(trim_pipe), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGUSR1);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    ServerOptions o = TestOptions(pa);
    o.max_streams = 256;
    spdlog::set_level(spdlog::level::err);  // the stream's speed refusals would log a line each
    int port = -1;
    {
      Server server(o);
      server.Start();
      port = server.port();
      if (::write(port_pipe[1], &port, sizeof port) != sizeof port) ::_exit(3);
      // SIGUSR1: return the allocator's free pages to the system (malloc_trim), then
      // answer on the pipe; what stays resident is memory in use.
      for (int sig = 0; sigwait(&set, &sig) == 0 && sig == SIGUSR1;) {
        malloc_trim(0);
        const char done = 1;
        if (::write(trim_pipe[1], &done, 1) != 1) ::_exit(4);
      }
      server.Stop();
    }
    ::_exit(0);
  }
  int port = -1;
  ASSERT_EQ(::read(port_pipe[0], &port, sizeof port), static_cast<ssize_t>(sizeof port));
  auto child_rss_mb = [child] {
    const double kb = util::ProcStatusField("VmRSS", child);
    return kb < 0 ? -1 : kb / 1024.0;
  };
  std::atomic<int> failures{0};
  auto run = [&](int n, int seed, int clients) {
    std::vector<std::thread> ts;
    for (int w = 0; w < clients; ++w)
      ts.emplace_back([&, w] {
        auto c = Client(port);
        std::mt19937 rng(seed + w);
        for (int k = 0; k < n / clients; ++k) {
          const Probe& p = probes[rng() % probes.size()];
          json b = QueryBody(p.az, p.zen, p.t);
          if (k % 4 == 0) b["stream"] = fmt::format("s{}-{}", w, rng() % 500);  // more ids than max_streams: the oldest are dropped
          const bool bin = (k % 2) != 0;
          auto r = bin ? c->Post("/v1/query", {{"Accept", "application/octet-stream"}}, b.dump(), "application/json")
                       : c->Post("/v1/query", b.dump(), "application/json");
          if (!r || (r->status != 200 && r->status != 422)) ++failures;
        }
      });
    for (auto& t : ts) t.join();
  };
  const auto t0 = Clock::now();
  // Warm-up on as many connections as the server has workers (8), so that every worker
  // thread has its allocator arena and buffers (~3 MB each with glibc), and the stream table fills.
  run(20000, 1, 8);
  std::vector<double> rss, trimmed;
  auto measure = [&] {
    rss.push_back(child_rss_mb());
    ::kill(child, SIGUSR1);
    char done = 0;
    if (::read(trim_pipe[0], &done, 1) != 1) ++failures;
    trimmed.push_back(child_rss_mb());
  };
  measure();
  for (int round = 0; round < 5; ++round) {
    run(20000, 7 + round, 2);
    measure();
  }
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  ::kill(child, SIGTERM);
  int status = -1;
  ::waitpid(child, &status, 0);
  std::printf("server's resident memory [MB] after the warm-up (2 x 10^4 queries) and after each further 2 x 10^4 (10^5 in all): ");
  for (double r : rss) std::printf("%.1f ", r);
  std::printf("; after malloc_trim: ");
  for (double r : trimmed) std::printf("%.1f ", r);
  std::printf("(%.1f s, %d failed)\n", s, failures.load());
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_EQ(failures.load(), 0);
  EXPECT_GT(rss.front(), 0);
  // Stable: the memory in use (resident after malloc_trim) does not grow over the 10^5
  // queries after the warm-up; the raw figure includes the allocator's free pages.
  EXPECT_LT(trimmed.back() - trimmed.front(), 4.0);
  EXPECT_LT(*std::max_element(trimmed.begin(), trimmed.end()) - trimmed.front(), 4.0);
}

}  // namespace
}  // namespace fastcal::service
