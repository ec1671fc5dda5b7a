#include "app/calib_commands.h"

#include "app/common.h"
#include "calib/calibration.h"

#include <cmath>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace fastcal::app {

using nlohmann::json;

namespace {

json ReportJson(const models::ReflectorModel& m, const calib::CalibrationReport& r) {
  json released = json::array();
  for (const auto& rn : r.released) {
    const bool stroke = rn.limit == calib::NodeStatus::kMinStroke || rn.limit == calib::NodeStatus::kMaxStroke;
    const bool stress = rn.limit == calib::NodeStatus::kMaxMainStress;
    json j = {{"id", m.geometry().ids[rn.node]},
              {"limit", calib::NodeStatusName(rn.limit)},
              {"limit_value", rn.limit_value},
              {"limit_unit", stroke   ? "m"
                             : stress ? "Pa"
                                      : "N"},
              {"shape_error_m", rn.shape_error_m}};
    if (stress && rn.cable >= 0) {
      // The main cable held at the allowable stress, by its two end nodes.
      const fem::Cable& c = m.structure().cables[rn.cable];
      j["main_cable"] = {m.geometry().ids[c.end_a], m.geometry().ids[c.end_b]};
      j["holds"] = rn.follows ? "follows the other end (equal shape errors)" : "the cable at the allowable stress";
    }
    released.push_back(j);
  }
  return {{"converged", r.converged},
          {"message", r.message},
          {"iterations", r.iterations},
          {"active_set_rounds", r.active_set_rounds},
          {"factorizations", r.factorizations},
          {"aperture_nodes", r.aperture_nodes},
          {"shape_rms_m", r.shape_rms_m},
          {"shape_rms_without_released_m", r.shape_rms_tracking_m},
          {"max_shape_error_m", r.max_shape_error_m},
          {"max_shape_error_released_m", r.max_shape_error_released_m},
          {"equilibrium_residual_n", r.equilibrium_residual_n},
          {"released", released},
          {"down_tension_n", {r.min_down_tension_n, r.max_down_tension_n}},
          {"main_stress_pa", {r.min_main_stress_pa, r.max_main_stress_pa}},
          {"stroke_m", {r.min_stroke_m, r.max_stroke_m}},
          {"slack_cables", r.slack_cables},
          {"safe", r.safe},
          {"violations", r.violations},
          {"verification_max_diff_m", r.verification_max_diff_m},
          {"time_s", r.time_s}};
}

}  // namespace

void RunCalibrate(const CalibrateArgs& a) {
  RequireFinite("--azimuth-deg", a.azimuth_deg);
  RequireFinite("--zenith-deg", a.zenith_deg);
  RequireFinite("--temperature-c", a.temperature_c);
  if (a.zenith_deg < 0 || a.zenith_deg > 40)
    throw std::runtime_error(fmt::format("--zenith-deg {} is outside [0, 40] deg (FAST's zenith range)", a.zenith_deg));
  if (a.out == a.report) throw std::runtime_error(fmt::format("--out and --report are the same file ({})", a.out));
  CheckOutputPath("--out", a.out, {a.model}, {{"id,stroke_m"}, ""}, a.overwrite);
  CheckOutputPath("--report", a.report, {a.model}, {{}, "\"format\": \"fastcal-calibration-report\""}, a.overwrite);
  models::ModelConfig config = models::LoadModelConfig(a.model);
  if (!a.convention.empty()) {
    if (a.convention == "fast")
      config.paraboloid = models::ParaboloidConvention::kFast;
    else if (a.convention == "cumcm")
      config.paraboloid = models::ParaboloidConvention::kCumcm;
    else
      throw std::runtime_error(fmt::format("--convention '{}' is unknown (fast or cumcm)", a.convention));
  }
  if (a.fixed_ear_plates) config.ring = models::RingModel::kFixed;
  if (std::string why; !models::CheckTemperature(config, a.temperature_c, &why)) throw std::runtime_error("--temperature-c " + why);
  spdlog::info("loading model {} (form-finding the base state)", a.model);
  const models::ReflectorModel m = models::ReflectorModel::FromConfig(std::move(config));
  const double az = std::fmod(std::fmod(a.azimuth_deg, 360.0) + 360.0, 360.0);
  spdlog::info("calibrating the paraboloid at azimuth {} deg, zenith {} deg, {} degC", az, a.zenith_deg, a.temperature_c);
  calib::VirtualCalibrator cal(m);
  const geometry::Paraboloid para(models::ParaboloidOf(m.config()), az, a.zenith_deg);
  const calib::CalibrationResult r = cal.Calibrate(para.axis(), a.temperature_c);
  spdlog::info("{}", r.report.BriefReport());
  json j = ReportHeader("fastcal-calibration-report");
  j["version"] = 1;
  j["model"] = ModelJson(m);
  j["apex"] = {{"azimuth_deg", az}, {"zenith_deg", a.zenith_deg}, {"axis", {para.axis().x(), para.axis().y(), para.axis().z()}}};
  j["temperature_c"] = a.temperature_c;
  j["paraboloid"] = {{"convention", m.config().paraboloid == models::ParaboloidConvention::kFast ? "fast" : "cumcm"},
                     {"vertex_offset_m", para.vertex_offset_m()},
                     {"focal_length_m", para.focal_length_m()},
                     {"aperture_diameter_m", m.config().aperture_diameter_m}};
  j["report"] = ReportJson(m, r.report);
  WriteFileAtomically(a.report, j.dump(1));
  if (!r.report.converged) {
    throw std::runtime_error(
        fmt::format("the calibration did not converge ({}; equilibrium residual {:.3g} N, largest "
                    "shape error {:.3g} m); {} says so, no strokes were written",
                    r.report.message, r.report.equilibrium_residual_n, r.report.max_shape_error_m, a.report));
  }
  WriteFileAtomically(a.out, models::StrokesCsv(r.strokes_m, m));
  spdlog::info("wrote {} and {}", a.out, a.report);
  if (!r.report.safe) spdlog::warn("the calibrated state breaks a safety limit: {}", fmt::join(r.report.violations, "; "));
}

void AddCalibrateOptions(CLI::App* cmd, CalibrateArgs* a) {
  AddModelOption(cmd, &a->model);
  cmd->add_option("--azimuth-deg", a->azimuth_deg, "Source azimuth, from +x toward +y [deg]")->capture_default_str();
  cmd->add_option("--zenith-deg", a->zenith_deg, "Source zenith angle, 0..40 [deg]")->capture_default_str();
  cmd->add_option("--temperature-c", a->temperature_c, "Uniform ambient temperature [degC]")->capture_default_str();
  cmd->add_option("--convention", a->convention, "Paraboloid convention: fast or cumcm [default: the model file's]");
  cmd->add_option("--out", a->out, "Strokes (CSV id,stroke_m [m], positive toward the centre)")->capture_default_str();
  cmd->add_option("--report", a->report, "Calibration report (JSON)")->capture_default_str();
  cmd->add_flag("--overwrite", a->overwrite, "Replace an existing --out or --report that is not a calibration output");
  cmd->add_flag("--fixed-ear-plates", a->fixed_ear_plates, "Hold the ear plates fixed instead of the ring-girder frame");
}

}  // namespace fastcal::app
