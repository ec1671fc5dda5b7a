// The service's connection guard (service/guarded_http.h) and the two refusals of the
// service that need a slow operation to provoke: the time limit per request (a client
// dribbling bytes within the per-read wait is still cut at the request's limit, 408),
// the request head refused at its limit while the client is still sending it (414,
// 431), half-closed clients answered, a refusal closes its connection (its unread body
// is never parsed as a request), pipelined requests answered in order, 409 for a
// reload while one runs, 503 for a batch over its time limit.
#include "tests/service_test_util.h"

#include <gtest/gtest.h>
#include <poll.h>

#include <atomic>
#include <condition_variable>
#include <cstring>
#include <fstream>
#include <future>
#include <mutex>
#include <string>
#include <vector>

namespace fastcal::service {
namespace {

using namespace fastcal::service::testing;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// A loopback connection for byte-level tests.
struct RawConnection {
  int fd = -1;
  explicit RawConnection(int port) {
    fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
      ::close(fd);
      fd = -1;
    }
  }
  ~RawConnection() {
    if (fd >= 0) ::close(fd);
  }
  bool Send(const std::string& s) { return fd >= 0 && ::send(fd, s.data(), s.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(s.size()); }
  // What has arrived within `wait_s` (0: only what is there now); `closed` if the server closed.
  std::string Receive(double wait_s, bool* closed = nullptr) {
    std::string got;
    const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(wait_s));
    for (;;) {
      pollfd p{fd, POLLIN, 0};
      const int ms =
          static_cast<int>(std::max<long long>(0, std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()).count()));
      if (::poll(&p, 1, ms) <= 0) break;
      char buf[65536];
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n <= 0) {
        if (closed) *closed = true;
        break;
      }
      got.append(buf, static_cast<size_t>(n));
    }
    return got;
  }
};

// Statuses of the answers in `raw`, in order.
std::vector<int> Statuses(const std::string& raw) {
  std::vector<int> out;
  for (size_t at = raw.find("HTTP/1.1 "); at != std::string::npos; at = raw.find("HTTP/1.1 ", at + 1))
    out.push_back(std::atoi(raw.c_str() + at + 9));
  return out;
}

struct Served {
  TempDir dir{"svc_guard"};
  std::string path = WriteDb(dir.path, "a.h5");
  std::string valid = QueryBody(30, 15, 10).dump();
  std::string request =
      "POST /v1/query HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(valid.size()) +
      "\r\n\r\n" + valid;
};

TEST(ServiceGuard, ADribblingClientIsCutAtTheRequestTimeLimitWith408) {
  Served s;
  ServerOptions o = TestOptions(s.path);
  o.read_timeout_s = 1.0;
  Server server(o);
  server.Start();
  // One byte every 0.1 s: each read waits far less than the limit, the request as a
  // whole would take ~24 s. It must be cut at ~1 s, answered 408, and closed.
  RawConnection c(server.port());
  ASSERT_GE(c.fd, 0);
  const auto t0 = Clock::now();
  std::string got;
  bool closed = false;
  for (size_t i = 0; i < s.request.size() && !closed && got.empty(); ++i) {
    c.Send(s.request.substr(i, 1));
    got = c.Receive(0.1, &closed);
  }
  if (got.empty()) got = c.Receive(2.0, &closed);
  const double cut_s = SecondsSince(t0);
  EXPECT_EQ(RawStatus(got), 408) << got.substr(0, 200);
  EXPECT_NE(got.find("read_timeout_s"), std::string::npos) << got;
  EXPECT_GE(cut_s, 0.95);
  EXPECT_LT(cut_s, 2.5);  // the limit plus generous scheduling slack; the whole request would need ~24 s
  c.Receive(1.0, &closed);
  EXPECT_TRUE(closed);
  // A client as slow per read but done within the limit is served.
  RawConnection d(server.port());
  const size_t half = s.request.size() / 2;
  d.Send(s.request.substr(0, half));
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  d.Send(s.request.substr(half));
  EXPECT_EQ(RawStatus(d.Receive(3.0)), 200);
  server.Stop();
}

TEST(ServiceGuard, TheHeadIsRefusedAtItsLimitWhileTheClientIsStillSending) {
  Served s;
  ServerOptions o = TestOptions(s.path);
  o.read_timeout_s = 30;  // far longer than the test: a refusal must not wait for it
  o.max_header_bytes = 4096;
  Server server(o);
  server.Start();
  {
    // Header lines without end: 431 once 4 KiB have come, the client never finishing.
    RawConnection c(server.port());
    c.Send("GET /v1/info HTTP/1.1\r\nHost: x\r\n");
    const auto t0 = Clock::now();
    std::string got;
    bool closed = false;
    for (int k = 0; k < 2000 && got.empty() && !closed; ++k) {
      if (!c.Send("X-Pad-" + std::to_string(k) + ": " + std::string(90, 'h') + "\r\n")) break;
      if (k % 10 == 0) got = c.Receive(0.001, &closed);
    }
    got += c.Receive(2.0, &closed);
    EXPECT_EQ(RawStatus(got), 431) << got.substr(0, 300);
    EXPECT_NE(got.find("max_header_bytes = 4096"), std::string::npos) << got;
    EXPECT_LT(SecondsSince(t0), 5.0);
    EXPECT_TRUE(closed);
  }
  {
    // A request line without end: 414 at 8 KiB.
    RawConnection c(server.port());
    c.Send("GET /v1/query?");
    std::string got;
    bool closed = false;
    for (int k = 0; k < 200 && got.empty() && !closed; ++k) {
      if (!c.Send(std::string(1000, 'a'))) break;
      got = c.Receive(0.005, &closed);
    }
    got += c.Receive(2.0, &closed);
    EXPECT_EQ(RawStatus(got), 414) << got.substr(0, 300);
  }
  {
    // Just under the limit: served.
    std::string pad;
    for (int k = 0; pad.size() + 200 < 4096; ++k) pad += "X-Pad-" + std::to_string(k) + ": " + std::string(60, 'h') + "\r\n";
    RawConnection c(server.port());
    c.Send("GET /healthz HTTP/1.1\r\nHost: x\r\n" + pad + "\r\n");
    EXPECT_EQ(RawStatus(c.Receive(3.0)), 200);
  }
  server.Stop();
}

TEST(ServiceGuard, HalfClosedClientsPipelinesAndClosesAfterRefusals) {
  Served s;
  Server server(TestOptions(s.path));
  server.Start();
  {
    // The client sends a request and shuts its sending side: it still gets the answer.
    RawConnection c(server.port());
    c.Send(s.request);
    ::shutdown(c.fd, SHUT_WR);
    EXPECT_EQ(RawStatus(c.Receive(3.0)), 200);
    // A truncated body, then the half-close: 400 naming it.
    RawConnection d(server.port());
    d.Send(s.request.substr(0, s.request.size() - 5));
    ::shutdown(d.fd, SHUT_WR);
    const std::string got = d.Receive(3.0);
    EXPECT_EQ(RawStatus(got), 400) << got;
    EXPECT_NE(got.find("closed its side"), std::string::npos) << got;
  }
  {
    // Three pipelined requests in one send: three answers in order.
    RawConnection c(server.port());
    c.Send(s.request + "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n" + s.request);
    std::string got;
    for (int k = 0; k < 30 && Statuses(got).size() < 3; ++k) got += c.Receive(0.1);
    EXPECT_EQ(Statuses(got), (std::vector<int>{200, 200, 200}));
  }
  {
    // A refusal before the body is read (413 from its Content-Length) closes the
    // connection: the body, itself a valid request, is never answered.
    ServerOptions o = TestOptions(s.path);
    o.max_body_bytes = 1024;
    Server small(o);
    small.Start();
    RawConnection c(small.port());
    const std::string body = std::string(2000 - s.request.size(), ' ') + s.request;
    c.Send("POST /v1/query HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) +
           "\r\n\r\n" + body);
    bool closed = false;
    const std::string got = c.Receive(3.0, &closed);
    EXPECT_EQ(Statuses(got), std::vector<int>{413}) << got;
    EXPECT_TRUE(closed);
    small.Stop();
  }
  server.Stop();
}

// The answer is gathered and sent in one go (service/guarded_http.cc): an interim
// "100 Continue" must still go out before the server waits for the body, and an answer
// larger than the socket buffers, to a client that reads slowly, must arrive whole and
// byte-identical to the same answer read at once (the partial sends and the wait for
// room are the path of the gathered send that a fast client never takes).
TEST(ServiceGuard, GatheredAnswersGoOutBeforeWaitsAndWholeToSlowReaders) {
  Served s;
  Server server(TestOptions(s.path));
  server.Start();
  {
    RawConnection c(server.port());
    ASSERT_TRUE(c.Send("POST /v1/query HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nExpect: 100-continue\r\nContent-Length: " +
                       std::to_string(s.valid.size()) + "\r\n\r\n"));
    const std::string interim = c.Receive(1.0);
    EXPECT_EQ(interim.rfind("HTTP/1.1 100", 0), 0u) << interim;
    ASSERT_TRUE(c.Send(s.valid));
    std::string got;
    for (int k = 0; k < 30 && Statuses(got).empty(); ++k) got += c.Receive(0.1);
    EXPECT_EQ(Statuses(got), std::vector<int>{200}) << got.substr(0, 300);
  }
  // A batch of 200 answers (~10 MB of JSON: more than the server's largest socket send
  // buffer, 4 MiB on Linux by default, and the client's 64 KiB receive buffer), fixed
  // request id so that the bodies compare.
  const auto direct = interp::Interpolator::Open(s.path);
  const std::vector<Probe> probes = ValidProbes(*direct, 200);
  json batch = {{"queries", json::array()}};
  for (const Probe& p : probes) batch["queries"].push_back(QueryBody(p.az, p.zen, p.t));
  const std::string body = batch.dump();
  const std::string request = "POST /v1/query/batch HTTP/1.1\r\nHost: x\r\nX-Request-Id: same\r\nContent-Type: application/json\r\nContent-Length: " +
                              std::to_string(body.size()) + "\r\n\r\n" + body;
  auto answer_body = [](const std::string& raw) {
    const size_t end = raw.find("\r\n\r\n");
    return end == std::string::npos ? std::string() : raw.substr(end + 4);
  };
  const std::string fast = RawExchange(server.port(), request, 30);
  ASSERT_EQ(RawStatus(fast), 200) << fast.substr(0, 300);
  const std::string expected = answer_body(fast);
  ASSERT_GT(expected.size(), size_t{8} << 20);
  {
    RawConnection c(server.port());
    const int small = 65536;
    ::setsockopt(c.fd, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
    ASSERT_TRUE(c.Send(request));
    std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the server's sends fill both buffers and wait
    std::string got;
    char chunk[2048];  // small reads: the server keeps waiting for room
    const auto end = Clock::now() + std::chrono::seconds(20);
    while (Clock::now() < end) {
      const size_t head = got.find("\r\n\r\n");
      if (head != std::string::npos && got.size() >= head + 4 + expected.size()) break;
      pollfd p{c.fd, POLLIN, 0};
      if (::poll(&p, 1, 1000) <= 0) break;
      const ssize_t n = ::recv(c.fd, chunk, sizeof chunk, 0);
      if (n <= 0) break;
      got.append(chunk, static_cast<size_t>(n));
    }
    EXPECT_EQ(RawStatus(got), 200);
    const std::string slow = answer_body(got);
    ASSERT_EQ(slow.size(), expected.size());
    size_t first_difference = 0;
    while (first_difference < slow.size() && slow[first_difference] == expected[first_difference]) ++first_difference;
    EXPECT_EQ(first_difference, expected.size()) << "the slowly read answer differs from byte " << first_difference;
  }
  server.Stop();
}

TEST(ServiceGuard, ASecondReloadWhileOneRunsIs409) {
  TempDir dir("svc_guard_reload");
  const std::string a = WriteDb(dir.path, "a.h5");
  DbVariant regenerated;
  regenerated.stroke_offset_m = 0.001;
  WriteDb(dir.path, "b.h5", regenerated);
  ServerOptions o = TestOptions(a, dir.path.string());
  // Hold the first reload between its checks and its open until the second was refused.
  std::mutex m;
  std::condition_variable cv;
  bool started = false, release = false;
  o.on_reload_stage = [&](const std::string& stage) {
    if (stage != "started") return;
    std::unique_lock<std::mutex> lock(m);
    started = true;
    cv.notify_all();
    cv.wait_for(lock, std::chrono::seconds(20), [&] { return release; });
  };
  Server server(o);
  server.Start();
  auto first = std::async(std::launch::async, [&] {
    auto c = Client(server.port(), 30);
    auto r = c->Post("/v1/reload", R"({"file": "b.h5"})", "application/json");
    return r ? r->status : -1;
  });
  {
    std::unique_lock<std::mutex> lock(m);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(20), [&] { return started; }));
  }
  auto c = Client(server.port());
  auto second = c->Post("/v1/reload", R"({"file": "a.h5"})", "application/json");
  ASSERT_TRUE(second);
  EXPECT_EQ(second->status, 409) << second->body;
  EXPECT_NE(json::parse(second->body)["error"]["message"].get<std::string>().find("already running"), std::string::npos);
  // Queries are answered while the reload is held, by the old database.
  auto q = c->Post("/v1/query", QueryBody(30, 15, 10).dump(), "application/json");
  ASSERT_TRUE(q);
  EXPECT_EQ(q->status, 200);
  EXPECT_EQ(json::parse(q->body)["database"]["file"], "a.h5");
  {
    std::lock_guard<std::mutex> lock(m);
    release = true;
  }
  cv.notify_all();
  EXPECT_EQ(first.get(), 200);
  EXPECT_EQ(server.identity().file, "b.h5");
  server.Stop();
}

TEST(ServiceGuard, ReloadStagesComeInOrderAndARefusalStopsAfterStarted) {
  TempDir dir("svc_guard_stages");
  const std::string a = WriteDb(dir.path, "a.h5");
  DbVariant regenerated;
  regenerated.stroke_offset_m = 0.001;
  WriteDb(dir.path, "b.h5", regenerated);
  {
    std::ofstream junk(dir.path / "junk.h5", std::ios::binary);
    junk << "not an HDF5 file";
  }
  ServerOptions o = TestOptions(a, dir.path.string());
  std::mutex m;
  std::vector<std::string> stages;
  o.on_reload_stage = [&](const std::string& stage) {
    std::lock_guard<std::mutex> lock(m);
    stages.push_back(stage);
  };
  Server server(o);
  server.Start();
  auto c = Client(server.port(), 30);
  auto ok = c->Post("/v1/reload", R"({"file": "b.h5"})", "application/json");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200) << ok->body;
  {
    std::lock_guard<std::mutex> lock(m);
    // No query holds the old database: it is freed on the reload thread, before the reply.
    EXPECT_EQ(stages, (std::vector<std::string>{"started", "opened", "swapped", "freed"}));
    stages.clear();
  }
  auto refused = c->Post("/v1/reload", R"({"file": "junk.h5"})", "application/json");
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 422) << refused->body;
  {
    std::lock_guard<std::mutex> lock(m);
    EXPECT_EQ(stages, std::vector<std::string>{"started"});
  }
  EXPECT_EQ(server.identity().file, "b.h5");
  server.Stop();
}

TEST(ServiceGuard, ABatchOverItsTimeLimitIs503AndWithinItIs200) {
  TempDir dir("svc_guard_batch");
  const std::string a = WriteDb(dir.path, "a.h5");
  const auto direct = interp::Interpolator::Open(a);
  const std::vector<Probe> probes = ValidProbes(*direct, 50);
  json batch = {{"queries", json::array()}};
  for (int k = 0; k < 300; ++k) {
    const Probe& p = probes[k % probes.size()];
    batch["queries"].push_back(QueryBody(p.az, p.zen, p.t));
  }
  // 300 queries of 2226 strokes take >= 10 ms on any machine (each reads 24 rows of
  // 2226 values and formats 2226 numbers); 1 ms is far below.
  ServerOptions o = TestOptions(a);
  o.max_batch = 300;
  o.max_request_s = 0.001;
  Server tight(o);
  tight.Start();
  auto c = Client(tight.port(), 30);
  auto r = c->Post("/v1/query/batch", batch.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 503) << r->body.substr(0, 300);
  EXPECT_NE(json::parse(r->body)["error"]["message"].get<std::string>().find("max_request_s"), std::string::npos);
  tight.Stop();
  o.max_request_s = 60;
  Server loose(o);
  loose.Start();
  auto d = Client(loose.port(), 60);
  auto ok = d->Post("/v1/query/batch", batch.dump(), "application/json");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_EQ(json::parse(ok->body)["count"], 300);
  loose.Stop();
}

}  // namespace
}  // namespace fastcal::service
