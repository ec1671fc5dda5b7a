#include "app/serve_command.h"

#include "app/common.h"

#include "service/server.h"

#include <spdlog/spdlog.h>

#include <memory>
#include <stdexcept>

namespace fastcal::app {

void RunServe(const ServeArgs& a) {
  const auto level = spdlog::level::from_str(a.log_level);
  if (level == spdlog::level::off && a.log_level != "off")
    throw std::runtime_error("--log-level '" + a.log_level + "' is unknown (trace, debug, info, warn, error, off)");
  spdlog::set_level(level);
  std::string why;
  if (!a.options.Check(&why)) throw std::runtime_error(why);
  service::Serve(a.options);
}

void AddServeOptions(CLI::App* cmd, ServeArgs* a) {
  service::ServerOptions& o = a->options;
  AddDatabaseOption(cmd, &o.db_path, "Database to serve (HDF5)");
  cmd->add_option("--db-dir", o.db_dir, "Directory whose files POST /v1/reload and SIGHUP may load (default: reload disabled)");
  cmd->add_option("--listen", o.listen_address, "Address to listen on (other than loopback only with --token-file)")->capture_default_str();
  cmd->add_option("--port", o.port, "TCP port (0: any free port, logged)")->capture_default_str();
  cmd->add_option("--token-file", o.token_file, "File holding the bearer token every request must carry");
  // Not --threads (the compute threads of the other commands, default all cores): the
  // number of HTTP workers; --threads is its old spelling, hidden.
  CLI::Option* http =
      cmd->add_option("--http-threads", o.threads, "HTTP worker threads (one connection each at a time)")->capture_default_str();
  cmd->add_option("--threads", o.threads, "old spelling of --http-threads")->group("")->excludes(http);
  cmd->add_option("--max-body-bytes", o.max_body_bytes, "Request body limit [bytes]")->capture_default_str();
  cmd->add_option("--max-header-bytes", o.max_header_bytes, "Request header limit [bytes]")->capture_default_str();
  cmd->add_option("--max-batch", o.max_batch, "Queries per batch")->capture_default_str();
  cmd->add_option("--read-timeout-s", o.read_timeout_s, "Longest time to receive one request, first byte to last (408 beyond) [s]")
      ->capture_default_str();
  cmd->add_option("--max-request-s", o.max_request_s, "Handler time limit of a batch [s]")->capture_default_str();
  cmd->add_option("--reload-threads", o.reload_threads, "Workers of a reload's open (0: all cores)")->capture_default_str();
  cmd->add_flag("--allow-failed", o.allow_failed_entries, "Serve a database with failed entries (their triangles are refused)");
  cmd->add_option("--stroke-min-m", o.limits.stroke_min_m, "Lowest stroke [m] if the database's model has none")->capture_default_str();
  cmd->add_option("--stroke-max-m", o.limits.stroke_max_m, "Highest stroke [m] if the database's model has none")->capture_default_str();
  cmd->add_option("--speed-tracking-max", o.limits.speed_tracking_max_m_per_s, "Tracking speed limit [m/s] if the model has none")
      ->capture_default_str();
  cmd->add_option("--speed-slewing-max", o.limits.speed_slewing_max_m_per_s, "Slewing speed limit [m/s] if the model has none")
      ->capture_default_str();
  cmd->add_option("--log-level", a->log_level, "trace, debug (every request), info, warn (4xx), error, off")->capture_default_str();
}

}  // namespace fastcal::app
