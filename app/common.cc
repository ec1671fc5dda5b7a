#include "app/common.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace fastcal::app {

void AddModelOption(CLI::App* cmd, std::string* model_path) {
  *model_path = models::DefaultModelPath();
  cmd->add_option("--model", *model_path, "Model file (TOML); default: the bundled FAST model")->capture_default_str();
}

void ExitWith(int code, const std::string& message) {
  spdlog::error("{}", message);
  throw CLI::RuntimeError(code);
}

void AddDatabaseOption(CLI::App* cmd, std::string* db, const std::string& description, bool required, bool positional_alias) {
  CLI::Option* opt = cmd->add_option("--db", *db, description);
  if (positional_alias) {
    CLI::Option* pos = cmd->add_option("db", *db, description)->group("");  // hidden: the old spelling
    opt->excludes(pos);
  }
  if (required)
    cmd->parse_complete_callback([db, cmd] {
      if (db->empty()) throw CLI::RequiredError(fmt::format("{}: --db FILE (the database)", cmd->get_name()));
    });
}

void AddThreadsOption(CLI::App* cmd, int* threads, const std::string& what) {
  cmd->add_option("--threads", *threads, fmt::format("Threads of {} (0: all cores)", what))
      ->capture_default_str()
      ->check(NonNegativeInteger());
}

int ResolveThreads(int threads) { return threads > 0 ? threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency())); }

models::ReflectorModel LoadModel(const std::string& path, bool fixed_ear_plates) {
  spdlog::info("loading model {} (form-finding the base state)", path);
  models::ModelConfig config = models::LoadModelConfig(path);
  if (fixed_ear_plates) config.ring = models::RingModel::kFixed;
  models::ReflectorModel m = models::ReflectorModel::FromConfig(std::move(config));
  spdlog::info("{}", m.form_finding_summary().BriefReport());
  return m;
}

CLI::Validator NonNegativeInteger() {
  return CLI::Validator(
      [](std::string& s) -> std::string {
        const size_t k = s.find_first_not_of(" \t");
        if (k != std::string::npos && s[k] == '-') return "'" + s + "' is negative: give an integer >= 0";
        if (s.find_first_not_of("0123456789", k == std::string::npos ? 0 : k) != std::string::npos || k == std::string::npos)
          return "'" + s + "' is not an integer >= 0";
        return std::string();
      },
      "UINT>=0");
}

double RequireFinite(const std::string& option, double value) {
  if (!std::isfinite(value)) throw std::runtime_error(fmt::format("{} must be a finite number (got {})", option, value));
  return value;
}

void CheckOutputPath(const std::string& flag, const std::string& path, const std::vector<std::string>& inputs, const OutputKind& kind,
                     bool overwrite) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::exists(path, ec)) return;
  for (const std::string& in : inputs)
    if (!in.empty() && fs::equivalent(path, in, ec))
      throw std::runtime_error(fmt::format("{} {} is one of this command's inputs ({}): refusing to write over it", flag, path, in));
  if (fs::is_directory(path, ec)) throw std::runtime_error(fmt::format("{} {} is a directory: give a file name", flag, path));
  if (overwrite) return;
  std::string text;
  if (std::FILE* f = std::fopen(path.c_str(), "rb")) {
    char buf[1 << 16];
    size_t n;
    while (text.size() < (size_t(64) << 20) && (n = std::fread(buf, 1, sizeof buf, f)) > 0) text.append(buf, n);
    std::fclose(f);
  }
  bool ours = false;
  for (const std::string& h : kind.csv_headers) ours = ours || text.compare(0, h.size(), h) == 0;
  if (!kind.json_marker.empty()) ours = ours || (!text.empty() && text.find(kind.json_marker) != std::string::npos);
  if (!ours)
    throw std::runtime_error(fmt::format(
        "{} {} exists and is not an output of this command: refusing to replace it (give --overwrite to replace it)", flag, path));
}

nlohmann::json ModelJson(const models::ReflectorModel& m) {
  return {{"path", m.config().path}, {"name", m.config().name}, {"sha256", m.hash()}};
}

nlohmann::json DatabaseIdentityJson(const std::string& path, const database::DatabaseHeader& h) {
  return {{"path", path},
          {"model_name", h.model_name},
          {"model_sha256", h.model_sha256},
          {"layout_sha256", h.layout_sha256},
          {"software_version", h.software_version},
          {"created_utc", h.created_utc},
          {"finished_utc", h.finished_utc},
          {"shard", h.shard}};
}

std::string SoftwareVersion() { return FASTCAL_VERSION; }

nlohmann::json ReportHeader(const std::string& format) {
  return {{"format", format}, {"format_version", 1}, {"software", SoftwareVersion()}};
}

}  // namespace fastcal::app
