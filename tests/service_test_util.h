// Helpers of the service tests: small databases in a directory, a server on a free
// loopback port, an HTTP client (cpp-httplib's), raw-socket requests, the answer parser.
#pragma once

#include "database/database.h"
#include "interp/interpolator.h"
#include "service/server.h"
#include "tests/synthetic_database.h"
#include "util/process.h"

#include <httplib.h>
#include <nlohmann/json.hpp>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace fastcal::service::testing {

namespace fs = std::filesystem;

// A fresh directory under the temp dir (removed by the destructor).
struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name) {
    path = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

// Variants of the synthetic database (tests/synthetic_database.h).
struct DbVariant {
  double stroke_offset_m = 0;  // added to every stroke (a "regenerated" database differs from the first)
  std::string model_name = "synthetic";
  std::string model_text;  // stored model text (limits)
  std::string created_utc = "2024-01-01T00:00:00Z";
  bool foreign_ids = false;      // other actuator ids
  bool drop_one_entry = false;   // incomplete
  int fail_t = -1, fail_p = -1;  // a failed entry
};

// Writes a synthetic database with `v` to dir/name; returns its path.
inline std::string WriteDb(const fs::path& dir, const std::string& name, const DbVariant& v = {}) {
  interp::SyntheticDb s = interp::MakeSynthetic("svc_" + name, v.fail_t, v.fail_p);
  fs::remove(s.path);
  s.header.model_name = v.model_name;
  s.header.model_text = v.model_text;
  s.header.model_sha256 = "sha-of-" + v.model_name;
  s.header.created_utc = v.created_utc;
  if (v.foreign_ids)
    for (auto& id : s.header.actuator_ids) id = "X" + id;
  for (auto& e : s.entries)
    if (e.status == database::EntryStatus::kConverged)
      for (auto& x : e.strokes_m) x += v.stroke_offset_m;
  if (v.drop_one_entry) s.entries.pop_back();
  const std::string path = (dir / name).string();
  database::WriteDatabase(path, s.header, s.entries);
  return path;
}

inline ServerOptions TestOptions(const std::string& db_path, const std::string& db_dir = "") {
  ServerOptions o;
  o.db_path = db_path;
  o.db_dir = db_dir;
  o.port = 0;
  o.threads = 8;
  o.open_threads = 2;
  o.read_timeout_s = 1;
  o.keep_alive_timeout_s = 2;
  return o;
}

inline std::unique_ptr<httplib::Client> Client(int port, double timeout_s = 5) {
  auto c = std::make_unique<httplib::Client>("127.0.0.1", port);
  c->set_tcp_nodelay(true);
  c->set_keep_alive(true);
  const auto t = std::chrono::duration<double>(timeout_s);
  c->set_read_timeout(std::chrono::duration_cast<std::chrono::microseconds>(t));
  c->set_connection_timeout(std::chrono::duration_cast<std::chrono::microseconds>(t));
  return c;
}

inline nlohmann::json QueryBody(double az, double zen, double t, const std::string& method = "improved") {
  return {{"azimuth_deg", az}, {"zenith_deg", zen}, {"temperature_c", t}, {"method", method}};
}

// Sends `raw` bytes on a new loopback connection (optionally `pause_s` between two
// halves), then reads until one complete answer (status line, headers, Content-Length
// bytes) has come, the server closes, or `timeout_s`; returns what came back.
// `half_close` shuts the sending side after the request (cpp-httplib then drops the
// connection unanswered, as for a vanished client).
inline std::string RawExchange(int port, const std::string& raw, double timeout_s = 3, double pause_s = 0, bool half_close = false) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return "";
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval tv{0, 100000};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::string got;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) {
    const size_t half = pause_s > 0 ? raw.size() / 2 : raw.size();
    ssize_t n = ::send(fd, raw.data(), half, MSG_NOSIGNAL);
    if (pause_s > 0 && n >= 0) {
      std::this_thread::sleep_for(std::chrono::duration<double>(pause_s));
      n = ::send(fd, raw.data() + half, raw.size() - half, MSG_NOSIGNAL);
    }
    if (half_close) ::shutdown(fd, SHUT_WR);
    char buf[65536];
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < deadline) {
      const ssize_t k = ::recv(fd, buf, sizeof buf, 0);
      if (k == 0) break;
      if (k < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) continue;
        break;
      }
      got.append(buf, static_cast<size_t>(k));
      const size_t end = got.find("\r\n\r\n");
      if (end == std::string::npos) continue;
      size_t length = 0;
      const size_t cl = got.find("Content-Length: ");
      if (cl != std::string::npos && cl < end) length = std::strtoul(got.c_str() + cl + 16, nullptr, 10);
      if (got.size() >= end + 4 + length) break;
    }
  }
  ::close(fd);
  return got;
}

// The HTTP status of a raw answer ("HTTP/1.1 400 ..."), or 0 if none came.
inline int RawStatus(const std::string& answer) {
  if (answer.rfind("HTTP/1.", 0) != 0 || answer.size() < 12) return 0;
  return std::atoi(answer.substr(9, 3).c_str());
}

// n apexes and temperatures that `ip` answers ok (the synthetic layout is a small patch
// around azimuth 30 deg, zenith 15 deg).
struct Probe {
  double az, zen, t;
};
inline std::vector<Probe> ValidProbes(const interp::Interpolator& ip, int n, unsigned seed = 5) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uaz(15, 45), uzen(8, 22), ut(0, 30);
  std::vector<Probe> out;
  while (static_cast<int>(out.size()) < n) {
    const Probe p{uaz(rng), uzen(rng), ut(rng)};
    if (ip.Query(p.az, p.zen, p.t).ok()) out.push_back(p);
  }
  return out;
}

// This process's resident memory [MB] (VmRSS), or -1 if unreadable.
inline double RssMb() {
  const double kb = util::ProcStatusField("VmRSS");
  return kb < 0 ? -1 : kb / 1024.0;
}

}  // namespace fastcal::service::testing
