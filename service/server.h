// The stroke service (issue 14, docs/service.md): a resident process that opens a
// database once and answers the controller's queries over HTTP/1.1 + JSON (or a
// float64 little-endian body), versioned under /v1, with safety checks on every
// answer, hot reload of a regenerated database, metrics and bearer-token security.
//
// Threads: the HTTP workers (options.threads, each serving one connection at a time),
// one accept thread, a reload thread while a reload runs. Queries read the database
// through an atomically loaded std::shared_ptr: a reload opens and verifies the new
// file on its own thread and swaps it in with one atomic store; queries in flight keep
// the old one alive until they finish, no query waits for an open.
#pragma once

#include "service/metrics.h"
#include "service/request.h"
#include "service/safety_limits.h"

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

namespace httplib {
class Server;
}

namespace fastcal::service {

struct ServerOptions {
  std::string db_path;                       // the database opened at start (required)
  std::string db_dir;                        // the only directory reloads may read (empty: reload disabled)
  std::string listen_address = "127.0.0.1";  // a loopback address, or any other with token_file
  int port = 8573;                           // TCP port; 0: any free port (see Server::port())
  std::string token_file;                    // file holding the bearer token (required off loopback); every request must carry it
  int threads = 16;                          // HTTP worker threads (each serves one connection at a time), 1..1024
  size_t max_body_bytes = 1 << 20;           // request body limit (413 beyond)
  size_t max_header_bytes = 8192;            // sum of the request's header lines (431 beyond); the request line <= 8 KiB (414)
  int max_batch = 256;                       // queries per batch (400 beyond)
  double read_timeout_s = 5;                 // longest time to receive one request, from its first byte to its last (408 beyond)
  double write_timeout_s = 5;                // longest wait to send the next bytes of an answer
  double max_request_s = 2;                  // handler time limit of a batch (503 beyond)
  int keep_alive_max_count = 10000;          // requests per connection
  double keep_alive_timeout_s = 5;           // idle time before a kept-alive connection is closed
  int max_streams = 1024;                    // stream ids kept (the least recently used is dropped beyond)
  int open_threads = 0;                      // workers of the first open (0: all cores)
  int reload_threads = 1;                    // workers of a reload's open (1: leaves the other cores to the queries)
  // The reload thread's (and its open's workers') priority: false, nice +10; true,
  // SCHED_IDLE (runs only when no query thread wants the core; docs/benchmarks.md).
  bool reload_sched_idle = false;
  bool allow_failed_entries = false;         // accept a database with failed entries at start
  LimitDefaults limits;                      // for limits the database's model text lacks
  // Called on the reload thread at each stage of a reload that passed the file checks:
  // "started" (before the open), "opened" (verified, not yet in service), "swapped",
  // then, once the queries in flight on the old database have finished (at most 10 s),
  // "freed" (the old tables were freed on the reload thread) or "released" (a query
  // still held them after 10 s: its thread frees them). It may block: the reload waits,
  // queries do not. Empty: none.
  std::function<void(const std::string& stage)> on_reload_stage;
  // True if the options are usable; otherwise `why` names the field and its value.
  // Refuses a non-loopback listen_address without token_file.
  bool Check(std::string* why) const;
};

// True for 127.0.0.0/8, ::1 and "localhost".
bool IsLoopbackAddress(const std::string& address);

// The identity of a served database (in every answer).
struct DatabaseIdentity {
  std::string file;  // file name (no directory)
  std::string model_name, model_sha256, layout_sha256, created_utc;
  int generation = 0;  // 0 for the first database, +1 per successful reload
};

struct ReloadSummary {
  bool ok = false;
  int http_status = 500;      // 200 ok; 400 bad name, 403 disabled or outside db_dir, 404 missing, 409 busy, 422 refused
  std::string message;        // why it was refused, or what was loaded
  DatabaseIdentity identity;  // of the database serving after the call
  double open_s = 0, verify_s = 0, total_s = 0;
  std::string BriefReport() const;
};

class Server {
 public:
  // Checks the options (std::invalid_argument with Check's message), reads the token
  // file and opens and verifies db_path (std::runtime_error naming the file and why).
  explicit Server(ServerOptions options);
  ~Server();  // Stop()
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Binds (std::runtime_error naming the address and port if it cannot) and serves on
  // background threads; returns once the socket listens.
  void Start();
  int port() const { return port_; }
  const ServerOptions& options() const { return options_; }
  // Graceful: stops accepting, lets requests in flight finish, joins every thread.
  void Stop();
  bool running() const;

  // Opens `request.file` from db_dir, verifies it and swaps it in (see docs/service.md
  // "Reload"); the database in service is untouched unless the summary is ok. Runs the
  // open on its own (lower-priority) thread; the caller waits. One at a time (409).
  ReloadSummary Reload(const ReloadRequest& request);
  // The same without waiting (SIGHUP): the result goes to the log and /v1/info.
  void ReloadInBackground(const ReloadRequest& request);
  DatabaseIdentity identity() const;

  struct Loaded;  // a database in service (server.cc)
  struct Impl;    // request handling (server.cc)

 private:
  ReloadSummary DoReload(const ReloadRequest& request);

  ServerOptions options_;
  std::string token_;
  std::shared_ptr<const Loaded> current_;  // read and written with std::atomic_load / std::atomic_store
  std::unique_ptr<httplib::Server> http_;
  std::unique_ptr<Impl> impl_;
  std::thread listen_thread_;
  std::mutex reload_mutex_;  // held by the running reload
  std::mutex background_mutex_;
  std::vector<std::thread> background_;  // SIGHUP reloads (joined by Stop)
  std::atomic<int> generation_{0};
  int port_ = 0;
  Metrics metrics_;
  std::chrono::steady_clock::time_point started_;
  mutable std::mutex last_reload_mutex_;
  std::string last_reload_;  // BriefReport of the last reload (for /v1/info)
  friend struct Impl;
};

// Runs a server until SIGTERM or SIGINT (graceful stop), reloading the current file's
// name from db_dir on SIGHUP. Blocks those signals in the calling thread before any
// thread starts (call it before creating threads). Throws what Server throws.
void Serve(const ServerOptions& options);

}  // namespace fastcal::service
