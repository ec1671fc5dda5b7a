#include "app/common.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace fastcal::app {

void AddModelOption(CLI::App* cmd, std::string* model_path) {
  *model_path = models::DefaultModelPath();
  cmd->add_option("--model", *model_path, "Model file (TOML); default: the bundled FAST model")->capture_default_str();
}

models::ReflectorModel LoadModel(const std::string& path, bool fixed_ear_plates) {
  spdlog::info("loading model {} (form-finding the base state)", path);
  models::ModelConfig config = models::LoadModelConfig(path);
  if (fixed_ear_plates) config.ring = models::RingModel::kFixed;
  models::ReflectorModel m = models::ReflectorModel::FromConfig(std::move(config));
  spdlog::info("{}", m.form_finding_summary().BriefReport());
  return m;
}

double RequireFinite(const std::string& option, double value) {
  if (!std::isfinite(value)) throw std::runtime_error(fmt::format("{} must be a finite number (got {})", option, value));
  return value;
}

nlohmann::json ModelJson(const models::ReflectorModel& m) {
  return {{"path", m.config().path}, {"name", m.config().name}, {"sha256", m.hash()}};
}

std::string SoftwareVersion() { return FASTCAL_VERSION; }

}  // namespace fastcal::app
