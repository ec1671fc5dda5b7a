#include "app/twin_commands.h"

#include "app/common.h"
#include "database/temperature_list.h"
#include "interp/interpolator.h"
#include "models/csv.h"
#include "studies/twin_study.h"
#include "twin/measurements.h"
#include "twin/model_update.h"
#include "twin/site_calibration.h"
#include "twin/twin.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>
#include <toml++/toml.h>

namespace fastcal::app {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

void AddTwinArgs(CLI::App* cmd, TwinArgs* a) {
  AddModelOption(cmd, &a->model);
  cmd->add_option("--twin", a->twin_file, "Twin deviations file (TOML) [default: models/fast/twin.toml]");
  cmd->add_option("--seed", a->seed, "Seed of the twin (deviations, reference error, measurement noise)")
      ->capture_default_str()
      ->check(NonNegativeInteger());
}

twin::TwinConfig LoadTwin(const TwinArgs& a) {
  const std::string path = a.twin_file.empty() ? twin::DefaultTwinPath() : a.twin_file;
  spdlog::info("twin file {}, seed {}", path, a.seed);
  return twin::LoadTwinConfig(path);
}

json Stats(const Eigen::VectorXd& v) {
  return {{"mean", v.mean()}, {"rms", std::sqrt(v.squaredNorm() / v.size())}, {"min", v.minCoeff()}, {"max", v.maxCoeff()}};
}

json TwinJson(const twin::Twin& t, const models::ReflectorModel& m) {
  json params = json::array();
  for (const auto& p : t.config().parameters)
    params.push_back({{"key", p.key}, {"value", p.value}, {"unit", p.unit}, {"source", p.source}, {"note", p.note}});
  const Eigen::VectorXd e_gpa = t.truth().ea_scale * m.config().e_pa * 1e-9;
  return {{"file", t.config().path},
          {"seed", t.seed()},
          {"parameters", params},
          {"as_built_sha256", t.as_built().hash()},
          {"main_length_error_m", Stats(t.truth().main_length_m)},
          {"down_length_error_m", Stats(t.truth().down_length_m)},
          {"actuator_offset_m", Stats(t.truth().actuator_offset_m)},
          {"cable_modulus_gpa", Stats(e_gpa)},
          {"reference_offset_m", {t.reference_error().offset_m.x(), t.reference_error().offset_m.y(), t.reference_error().offset_m.z()}},
          {"reference_rotation_rad",
           {t.reference_error().rotation_rad.x(), t.reference_error().rotation_rad.y(), t.reference_error().rotation_rad.z()}}};
}

json RecordJson(const studies::ShapeRecord& r) {
  return {{"label", r.label},
          {"azimuth_deg", r.azimuth_deg},
          {"zenith_deg", r.zenith_deg},
          {"temperature_c", r.temperature_c},
          {"measured_rms_m", r.measured_rms_m},
          {"true_rms_m", r.true_rms_m},
          {"iterations", r.iterations},
          {"measurements", r.measurements},
          {"converged", r.converged},
          {"message", r.message},
          {"scored_nodes", std::count(r.scored.begin(), r.scored.end(), true)}};
}

}  // namespace

void RunTwin(const TwinCommandArgs& args) {
  const TwinArgs& a = args.twin;
  const std::string& out_dir = args.out_dir;
  const twin::TwinConfig c = LoadTwin(a);  // (before the model: a bad file fails at once)
  const models::ReflectorModel m = LoadModel(a.model);
  twin::Twin twin(m, c, a.seed);
  fs::create_directories(out_dir);
  const Eigen::VectorXd eff = twin::EffectiveDownLengthTruth(&twin);
  std::string csv = "id,down_length_error_m,actuator_offset_m,effective_down_length_m,down_ea_scale\n";
  for (int i = 0; i < m.num_nodes(); ++i)
    csv += fmt::format("{},{:.9e},{:.9e},{:.9e},{:.9e}\n", m.geometry().ids[i], twin.truth().down_length_m[i],
                       twin.truth().actuator_offset_m[i], eff[i], twin.truth().ea_scale[m.down_begin() + i]);
  WriteFileAtomically((fs::path(out_dir) / "twin_truth.csv").string(), csv);
  const twin::TwinResponse rest = twin.Apply(m.base_strokes(), m.config().reference_temperature_c);
  const Eigen::VectorXd g = twin::ShapeErrors(m, nullptr, rest.positions_m);
  json j = ReportHeader("fastcal-twin");
  j.update(TwinJson(twin, m));
  j["model"] = ModelJson(m);
  j["rest_state_radial_error_m"] = Stats(g);
  WriteFileAtomically((fs::path(out_dir) / "twin.json").string(), j.dump(1));
  spdlog::info(
      "twin seed {}: down-cable errors RMS {:.2f} mm, actuator offsets RMS {:.2f} mm, modulus {:.1f} GPa mean; at the "
      "nominal S0 the nodes are {:.2f} mm RMS off the sphere (largest {:.1f} mm)",
      a.seed, std::sqrt(twin.truth().down_length_m.squaredNorm() / m.num_nodes()) * 1e3,
      std::sqrt(twin.truth().actuator_offset_m.squaredNorm() / m.num_nodes()) * 1e3, twin.truth().ea_scale.mean() * m.config().e_pa * 1e-9,
      std::sqrt(g.squaredNorm() / g.size()) * 1e3, g.cwiseAbs().maxCoeff() * 1e3);
  spdlog::info("wrote {}/twin_truth.csv and {}/twin.json", out_dir, out_dir);
}

namespace {

// One round of site calibration on a survey file (issue 16): no twin, the model without
// form-finding (only its geometry, actuator axes and ranges are used).
void RunSiteRound(const SiteArgs& a) {
  if (a.strokes.empty()) throw std::runtime_error("--measurements needs --strokes (the commanded strokes the survey measured)");
  models::LoadOptions lo;
  lo.form_find = false;
  spdlog::info("loading model {} (no form-finding)", a.twin.model);
  const models::ReflectorModel m = models::ReflectorModel::Load(a.twin.model, lo);
  const twin::Survey survey = twin::ReadSurvey(a.measurements, m, a.strokes);
  const Eigen::VectorXd commanded = models::ReadStrokes(a.strokes, m);
  const twin::SurveyFrameFit fit = twin::FitSurveyFrame(survey, m);
  spdlog::info("{}", fit.BriefReport());
  const twin::ModelFrameNodes nodes = twin::NodesInModelFrame(survey, fit, m);
  twin::SiteCalibrationOptions o;
  o.gain = a.gain;
  o.tolerance_m = (survey.state.paraboloid ? a.epsilon_mm : a.base_epsilon_mm) * 1e-3;
  std::string why;
  if (!o.Check(&why)) throw std::runtime_error("site-calibration options: " + why);
  std::unique_ptr<calib::TargetSurface> target;
  if (survey.state.paraboloid) {
    const geometry::Paraboloid para(models::ParaboloidOf(m.config()), survey.state.apex_azimuth_deg, survey.state.apex_zenith_deg);
    target = std::make_unique<calib::TargetSurface>(para, m.geometry().nodes_m);
  }
  const twin::SiteRoundResult r = twin::SiteCalibrationRound(m, target.get(), nodes, commanded, o);
  spdlog::info("{}", r.BriefReport());
  json j = ReportHeader("fastcal-site-calibration-round");
  j["model"] = {{"path", m.config().path}, {"name", m.config().name}};
  j["survey"] = {{"path", survey.path},
                 {"sha256", survey.sha256},
                 {"state", survey.state.paraboloid ? "paraboloid" : "base_sphere"},
                 {"temperature_c", survey.state.temperature_c},
                 {"strokes_file", a.strokes},
                 {"strokes_sha256", survey.state.strokes_sha256}};
  if (survey.state.paraboloid)
    j["survey"]["apex"] = {{"azimuth_deg", survey.state.apex_azimuth_deg}, {"zenith_deg", survey.state.apex_zenith_deg}};
  j["frame"] = {{"frame", twin::SurveyFrameName(fit.frame)},
                {"references", fit.references},
                {"translation_m", {fit.translation_m.x(), fit.translation_m.y(), fit.translation_m.z()}},
                {"scale", fit.scale},
                {"residual_rms_m", fit.rms_m},
                {"residual_max_m", fit.max_m},
                {"residual_max_line", fit.worst_line}};
  j["frame"]["rotation"] = json::array();
  for (int k = 0; k < 3; ++k) j["frame"]["rotation"].push_back({fit.rotation(k, 0), fit.rotation(k, 1), fit.rotation(k, 2)});
  json not_measured = json::array();
  for (const int i : r.not_measured) not_measured.push_back(m.geometry().ids[i]);
  j["round"] = {{"converged", r.converged},
                {"message", r.message},
                {"measured_rms_m", r.measured_rms_m},
                {"epsilon_m", r.tolerance_m},
                {"largest_error_m", r.largest_error_m},
                {"largest_error_node", r.largest_error_node >= 0 ? m.geometry().ids[r.largest_error_node] : ""},
                {"measured", r.measured},
                {"scored", r.scored},
                {"clamped", r.clamped},
                {"not_measured_policy", "held at the commanded stroke"},
                {"not_measured", not_measured},
                {"gain", o.gain}};
  WriteFileAtomically(a.report, j.dump(1));
  WriteFileAtomically(a.out, models::StrokesCsv(r.next_strokes_m, m));
  spdlog::info("wrote {} ({}) and {}", a.out, r.converged ? "the commanded strokes: converged" : "the next strokes", a.report);
}

}  // namespace

void RunSiteCalibrate(const SiteArgs& a) {
  if (!a.measurements.empty()) return RunSiteRound(a);
  if (!a.strokes.empty()) throw std::runtime_error("--strokes is only for a round on a survey (--measurements)");
  RequireFinite("--azimuth-deg", a.azimuth_deg);
  RequireFinite("--zenith-deg", a.zenith_deg);
  RequireFinite("--temperature-c", a.temperature_c);
  if (a.zenith_deg < 0 || a.zenith_deg > 40) throw std::runtime_error(fmt::format("--zenith-deg {} is outside [0, 40] deg", a.zenith_deg));
  const models::ReflectorModel m = LoadModel(a.twin.model);
  if (std::string why; !models::CheckTemperature(m.config(), a.temperature_c, &why)) throw std::runtime_error("--temperature-c " + why);
  twin::Twin twin(m, LoadTwin(a.twin), a.twin.seed);
  twin::SiteCalibrationOptions base;
  base.tolerance_m = a.base_epsilon_mm * 1e-3;
  base.repeats = a.base_repeats;
  base.max_iterations = a.max_iterations;
  base.gain = a.gain;
  std::string why;
  if (!base.Check(&why)) throw std::runtime_error("base-sphere options: " + why);
  const int n = m.num_nodes();
  const std::vector<bool> all(n, true);
  // The base sphere first (at T0 when a paraboloid follows): the stroke baseline.
  const double tb = a.base_sphere ? a.temperature_c : m.config().reference_temperature_c;
  twin::SiteCalibrationResult r = twin::SiteCalibrate(&twin, nullptr, tb, m.base_strokes(), all, all, base);
  spdlog::info("base sphere at {} degC: {}", tb, r.BriefReport());
  json j = ReportHeader("fastcal-site-calibration");
  j["model"] = ModelJson(m);
  j["twin"] = TwinJson(twin, m);
  auto rj = [](const twin::SiteCalibrationResult& s) {
    return json{{"converged", s.converged},
                {"message", s.message},
                {"iterations", s.iterations},
                {"measurements", s.measurements},
                {"measured_rms_m", s.measured_rms_m},
                {"true_rms_m", s.true_rms_m},
                {"min_down_tension_n", s.min_down_tension_n},
                {"time_s", s.time_s}};
  };
  j["base_sphere"] = rj(r);
  j["base_sphere"]["temperature_c"] = tb;
  if (!a.base_sphere) {
    if (!r.converged) {
      WriteFileAtomically(a.report, j.dump(1));
      throw std::runtime_error(fmt::format("the base sphere did not reach epsilon ({}); {} says so", r.message, a.report));
    }
    const Eigen::VectorXd s0_correction = r.strokes_m - m.base_strokes();
    calib::VirtualCalibrator cal(m);
    const geometry::Paraboloid para(models::ParaboloidOf(m.config()), a.azimuth_deg, a.zenith_deg);
    const calib::CalibrationResult vc = cal.Calibrate(para.axis(), a.temperature_c);
    if (!vc.report.converged) throw std::runtime_error("the nominal virtual calibration failed: " + vc.report.BriefReport());
    twin::SiteCalibrationOptions po = base;
    po.tolerance_m = a.epsilon_mm * 1e-3;
    po.repeats = a.repeats;
    if (!po.Check(&why)) throw std::runtime_error("paraboloid options: " + why);
    r = twin::SiteCalibrateParaboloid(&twin, para, vc, s0_correction, a.temperature_c, po).result;
    spdlog::info("paraboloid ({}, {}) at {} degC: {}", a.azimuth_deg, a.zenith_deg, a.temperature_c, r.BriefReport());
    j["paraboloid"] = rj(r);
    j["paraboloid"]["apex"] = {{"azimuth_deg", a.azimuth_deg}, {"zenith_deg", a.zenith_deg}};
    j["paraboloid"]["temperature_c"] = a.temperature_c;
    j["paraboloid"]["released_in_virtual_calibration"] = vc.report.released.size();
  }
  WriteFileAtomically(a.report, j.dump(1));
  if (!r.converged)
    throw std::runtime_error(
        fmt::format("the site calibration did not reach epsilon ({}); {} says so, no strokes written", r.message, a.report));
  WriteFileAtomically(a.out, models::StrokesCsv(r.strokes_m, m));
  spdlog::info("wrote {} and {}", a.out, a.report);
}

namespace {

// Parses "azimuth_deg,zenith_deg,temperature_c" states of `option`; throws naming the
// option and the state unless zenith is in [0, 40] deg and the temperature in the
// model's range.
std::vector<std::vector<double>> ParseStates(const std::string& option, const std::vector<std::string>& states,
                                             const models::ModelConfig& cfg) {
  const std::string need = "need azimuth_deg,zenith_deg,temperature_c with zenith in [0, 40] deg and the temperature in the model's range";
  std::vector<std::vector<double>> out;
  for (const std::string& e : states) {
    out.push_back(ParseDoubleList(option, e));
    const std::vector<double>& v = out.back();
    if (v.size() != 3 || v[1] < 0 || v[1] > cfg.max_zenith_deg || !models::CheckTemperature(cfg, v[2]))
      throw std::runtime_error(fmt::format("{} '{}': {}", option, e, need));
  }
  return out;
}

// One more paraboloid site-calibrated on the twin for the model update: the nominal
// virtual calibration plus the site base-sphere correction, then the loop of
// `options`. Appends its summary to `log_json`.
twin::ObservedState SiteCalibratedState(const models::ReflectorModel& m, twin::Twin* twin, const std::string& label,
                                        const std::vector<double>& v, const Eigen::VectorXd& base_correction_m,
                                        const twin::SiteCalibrationOptions& options, json* log_json) {
  calib::VirtualCalibrator cal(m);
  const geometry::Paraboloid para(models::ParaboloidOf(m.config()), v[0], v[1]);
  const calib::CalibrationResult vc = cal.Calibrate(para.axis(), v[2]);
  if (!vc.report.converged) throw std::runtime_error(label + ": virtual calibration failed: " + vc.report.BriefReport());
  const twin::SiteCalibrationResult sc = twin::SiteCalibrateParaboloid(twin, para, vc, base_correction_m, v[2], options).result;
  spdlog::info("{} ({}, {}) at {} degC: {}", label, v[0], v[1], v[2], sc.BriefReport());
  log_json->push_back({{"azimuth_deg", v[0]},
                       {"zenith_deg", v[1]},
                       {"temperature_c", v[2]},
                       {"measured_rms_m", sc.measured_rms_m.back()},
                       {"true_rms_m", sc.true_rms_m.back()},
                       {"iterations", sc.iterations},
                       {"converged", sc.converged}});
  return twin::ObservationOf(label, sc, v[2], twin->config(), options.repeats);
}

// Runs the model update on `obs`, logs and writes update_down_cables.csv (via `out`),
// and returns the "update" JSON block. Throws if the update is not usable.
json UpdateAndReport(const models::ReflectorModel& m, twin::Twin* twin, const std::vector<twin::ObservedState>& obs,
                     const twin::ModelUpdateOptions& uo, const std::function<std::string(const std::string&)>& out,
                     twin::ModelUpdateResult* result) {
  spdlog::info("model update from {} calibrated states ({} down-cable corrections, modulus, reference offset)", obs.size(), m.num_nodes());
  twin::ModelUpdateResult up = twin::UpdateModel(m, obs, uo);
  spdlog::info("{}", up.summary.BriefReport());
  if (!up.summary.usable) throw std::runtime_error("the model update failed: " + up.summary.BriefReport());
  const Eigen::VectorXd truth = twin::EffectiveDownLengthTruth(twin);
  const Eigen::VectorXd err = up.down_length_m - truth;
  const double e_twin = twin->truth().ea_scale.mean();
  spdlog::info(
      "down-cable corrections: truth RMS {:.2f} mm, estimate error RMS {:.3f} mm (largest {:.2f} mm); EA scale {:.4f} "
      "(twin mean {:.4f}); reference offset ({:.2f}, {:.2f}, {:.2f}) mm (truth ({:.2f}, {:.2f}, {:.2f}) mm)",
      std::sqrt(truth.squaredNorm() / truth.size()) * 1e3, std::sqrt(err.squaredNorm() / err.size()) * 1e3, err.cwiseAbs().maxCoeff() * 1e3,
      up.ea_scale, e_twin, up.reference_offset_m.x() * 1e3, up.reference_offset_m.y() * 1e3, up.reference_offset_m.z() * 1e3,
      twin->reference_error().offset_m.x() * 1e3, twin->reference_error().offset_m.y() * 1e3, twin->reference_error().offset_m.z() * 1e3);
  {
    std::string csv = "id,truth_effective_down_length_m,estimated_down_length_m\n";
    for (int i = 0; i < m.num_nodes(); ++i) csv += fmt::format("{},{:.9e},{:.9e}\n", m.geometry().ids[i], truth[i], up.down_length_m[i]);
    WriteFileAtomically(out("update_down_cables.csv"), csv);
  }
  json j = {{"states", obs.size()},
            {"summary", up.summary.BriefReport()},
            {"ceres", up.summary.ceres_report},
            {"initial_rms_m", up.summary.initial_rms_m},
            {"final_rms_m", up.summary.final_rms_m},
            {"down_truth_rms_m", std::sqrt(truth.squaredNorm() / truth.size())},
            {"down_error_rms_m", std::sqrt(err.squaredNorm() / err.size())},
            {"down_error_max_m", err.cwiseAbs().maxCoeff()},
            {"ea_scale", up.ea_scale},
            {"ea_scale_twin_mean", e_twin},
            {"reference_offset_m", {up.reference_offset_m.x(), up.reference_offset_m.y(), up.reference_offset_m.z()}},
            {"time_s", up.summary.time_s}};
  *result = std::move(up);
  return j;
}

// The model update's observed states as survey files in `dir` (docs/measurements.md):
// state_K.csv (identity frame, every node target) and its commanded strokes
// state_K_strokes.csv, K = 0 the base sphere, 1-6 the section-4 paraboloids, then the
// extra states; surveys.txt lists the surveys in that order (the update's order).
void WriteStudySurveys(const models::ReflectorModel& m, const studies::Section4Result& s4, const std::vector<std::vector<double>>& extra,
                       const std::vector<twin::ObservedState>& obs, const std::string& dir) {
  fs::create_directories(dir);
  std::string list;
  for (size_t k = 0; k < obs.size(); ++k) {
    twin::SurveyState st;
    if (k > 0) {
      st.paraboloid = true;
      const bool s4p = k <= s4.paraboloids.size();
      st.apex_azimuth_deg = s4p ? s4.paraboloids[k - 1].azimuth_deg : extra[k - 1 - s4.paraboloids.size()][0];
      st.apex_zenith_deg = s4p ? s4.paraboloids[k - 1].zenith_deg : extra[k - 1 - s4.paraboloids.size()][1];
    }
    const std::string strokes = (fs::path(dir) / fmt::format("state_{}_strokes.csv", k)).string();
    WriteFileAtomically(strokes, models::StrokesCsv(obs[k].strokes_m, m));
    st.strokes_file = fs::path(strokes).filename().string();
    st.strokes_sha256 = twin::FileSha256(strokes);
    const std::string survey = (fs::path(dir) / fmt::format("state_{}.csv", k)).string();
    WriteFileAtomically(survey, twin::SurveyCsv(twin::SurveyOfObservation(obs[k], m, st), m));
    twin::ReadSurvey(survey, m, strokes);  // as the update will read it
    list += fs::path(survey).filename().string() + "\n";
  }
  WriteFileAtomically((fs::path(dir) / "surveys.txt").string(), list);
  spdlog::info("wrote the {} states of the model update as surveys in {} (surveys.txt lists them in order)", obs.size(), dir);
}

}  // namespace

void RunTwinStudy(const StudyArgs& a) {
  // Check the extra states and the temperatures before any work.
  const std::vector<double> e2e_temperatures = database::ParseTemperatureList("--temperatures-c", a.temperatures);
  if (a.patch_rings < 1 || a.patch_rings > 4) throw std::runtime_error(fmt::format("--patch-rings {} is outside 1..4", a.patch_rings));
  const twin::TwinConfig tc = LoadTwin(a.twin);
  const models::ReflectorModel m = LoadModel(a.twin.model);
  const std::vector<std::vector<double>> extra = ParseStates("--extra-state", a.extra_states, m.config());
  twin::Twin twin(m, tc, a.twin.seed);
  fs::create_directories(a.out_dir);
  auto out = [&](const std::string& f) { return (fs::path(a.out_dir) / f).string(); };
  const auto log = [](const std::string& s) { spdlog::info("{}", s); };
  json j = ReportHeader("fastcal-twin-study");
  j["model"] = ModelJson(m);
  j["twin"] = TwinJson(twin, m);
  // Section 4.
  studies::Section4Options so;
  const studies::Section4Result s4 = studies::RunSection4(m, &twin, so, log);
  j["section4"] = {{"apex", {{"azimuth_deg", so.apex_azimuth_deg}, {"zenith_deg", so.apex_zenith_deg}}},
                   {"triangle_in_default_layout", s4.triangle},
                   {"base_sphere", RecordJson(s4.base)},
                   {"open_loop", RecordJson(s4.open_loop)},
                   {"open_loop_nominal", RecordJson(s4.open_loop_nominal)},
                   {"time_s", s4.time_s}};
  for (const auto& p : s4.paraboloids) j["section4"]["paraboloids"].push_back(RecordJson(p));
  {
    std::string csv =
        "id,x_m,y_m,z_m,base_measured_m,base_true_m,open_loop_measured_m,open_loop_true_m,open_loop_scored,"
        "open_loop_nominal_true_m\n";
    for (int i = 0; i < m.num_nodes(); ++i) {
      const auto& x = m.geometry().nodes_m[i];
      csv += fmt::format("{},{:.4f},{:.4f},{:.4f},{:.17g},{:.17g},{:.17g},{:.17g},{},{:.17g}\n", m.geometry().ids[i], x.x(), x.y(), x.z(),
                         s4.base.measured_error_m[i], s4.base.true_error_m[i], s4.open_loop.measured_error_m[i],
                         s4.open_loop.true_error_m[i], s4.open_loop.scored[i] ? 1 : 0, s4.open_loop_nominal.true_error_m[i]);
    }
    WriteFileAtomically(out("section4_nodes.csv"), csv);
    std::string pc = "label,azimuth_deg,zenith_deg,temperature_c,measured_rms_m,true_rms_m,iterations,converged\n";
    for (const auto& p : s4.paraboloids)
      pc += fmt::format("{},{:.4f},{:.4f},{},{:.17g},{:.17g},{},{}\n", p.label, p.azimuth_deg, p.zenith_deg, p.temperature_c,
                        p.measured_rms_m, p.true_rms_m, p.iterations, p.converged ? 1 : 0);
    WriteFileAtomically(out("section4_paraboloids.csv"), pc);
  }
  WriteFileAtomically(out("study.json"), j.dump(1));
  // (--skip-update with --surveys-dir: the update's states written, the update not run.)
  if (a.skip_update && a.surveys_dir.empty()) return;
  // Model update.
  twin::ModelUpdateOptions uo;
  uo.num_threads = ResolveThreads(a.threads);
  uo.max_iterations = a.update_iterations;
  std::vector<twin::ObservedState> obs = studies::Section4Observations(s4, twin, so);
  // Extra site-calibrated paraboloids (other apexes and temperatures) for the update.
  for (size_t k = 0; k < extra.size(); ++k)
    obs.push_back(SiteCalibratedState(m, &twin, "extra " + a.extra_states[k], extra[k], s4.base.strokes_m - m.base_strokes(), so.paraboloid,
                                      &j["extra_states"]));
  if (!a.surveys_dir.empty()) WriteStudySurveys(m, s4, extra, obs, a.surveys_dir);
  if (a.skip_update) {
    WriteFileAtomically(out("study.json"), j.dump(1));
    return;
  }
  twin::ModelUpdateResult up;
  j["update"] = UpdateAndReport(m, &twin, obs, uo, out, &up);
  WriteFileAtomically(out("study.json"), j.dump(1));
  if (a.skip_end_to_end) return;
  // End to end.
  const models::ReflectorModel updated = twin::ApplyDeviations(m, up.AsDeviations(m), "model update");
  studies::EndToEndOptions eo;
  eo.samples = a.samples;
  eo.rings = a.patch_rings;
  eo.seed = a.sample_seed;
  eo.threads = ResolveThreads(a.threads);
  eo.work_dir = a.out_dir;
  eo.temperatures_c = e2e_temperatures;
  const studies::EndToEndResult e2e = studies::RunEndToEnd(m, updated, &twin, s4.base.strokes_m, eo, log);
  std::string csv = "azimuth_deg,zenith_deg,temperature_c,rms_nominal_uncorrected_m,rms_nominal_m,rms_updated_m\n";
  for (const auto& s : e2e.samples)
    csv += fmt::format("{:.4f},{:.4f},{:.3f},{:.6e},{:.6e},{:.6e}\n", s.azimuth_deg, s.zenith_deg, s.temperature_c,
                       s.rms_nominal_uncorrected_m, s.rms_nominal_m, s.rms_updated_m);
  WriteFileAtomically(out("end_to_end.csv"), csv);
  j["end_to_end"] = {{"samples", e2e.samples.size()},
                     {"temperatures_c", eo.temperatures_c},
                     {"mean_rms_nominal_uncorrected_m", e2e.mean_rms_nominal_uncorrected_m},
                     {"mean_rms_nominal_m", e2e.mean_rms_nominal_m},
                     {"mean_rms_updated_m", e2e.mean_rms_updated_m},
                     {"max_rms_nominal_m", e2e.max_rms_nominal_m},
                     {"max_rms_updated_m", e2e.max_rms_updated_m},
                     {"build_time_s", e2e.build_time_s},
                     {"time_s", e2e.time_s}};
  WriteFileAtomically(out("study.json"), j.dump(1));
  spdlog::info(
      "end to end over {} samples: true aperture RMS nominal {:.2f} mm mean ({:.2f} max), updated {:.2f} mm mean ({:.2f} max); "
      "nominal without the base-sphere correction {:.1f} mm",
      e2e.samples.size(), e2e.mean_rms_nominal_m * 1e3, e2e.max_rms_nominal_m * 1e3, e2e.mean_rms_updated_m * 1e3,
      e2e.max_rms_updated_m * 1e3, e2e.mean_rms_nominal_uncorrected_m * 1e3);
}

// The model update on its own: the base sphere site-calibrated on the twin, then each
// --state, then Ceres; writes update.json and update_down_cables.csv (estimate vs the
// twin's truth).
namespace {

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open file", path));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The model update on survey files: a complete model folder in a.out (docs/measurements.md).
void RunUpdateFromSurveys(const UpdateArgs& a) {
  if (a.out.empty()) throw std::runtime_error("--measurements needs --out DIR (the updated model's folder)");
  if (a.threads < 0 || a.update_iterations < 1)
    throw std::runtime_error("--threads must be >= 0 (0: all cores) and --update-iterations >= 1");
  if (!(a.huber_k > 0) || a.robust_rounds < 1) throw std::runtime_error("--huber-k must be > 0 and --robust-rounds >= 1");
  const models::ReflectorModel m = LoadModel(a.twin.model);
  if (m.config().has_update)
    throw std::runtime_error(
        fmt::format("{}: the model is itself an updated model ([update]); update its parent model with all the surveys", m.config().path));
  const int n = m.num_nodes();
  std::vector<twin::ObservedState> obs;
  std::vector<twin::Survey> surveys;
  std::vector<twin::SurveyFrameFit> fits;
  std::vector<bool> any(n, false);
  long residuals = 0;
  for (const std::string& path : a.measurements) {
    // The commanded strokes: the header's file name, beside the survey (read once to
    // learn it, then again with the hash check).
    const twin::Survey first = twin::ReadSurvey(path, m);
    const std::string strokes_path = (fs::path(path).parent_path() / first.state.strokes_file).string();
    const twin::Survey s = twin::ReadSurvey(path, m, strokes_path);
    const twin::SurveyFrameFit fit = twin::FitSurveyFrame(s, m);
    spdlog::info("{}: {} node targets, {}", path, s.num_nodes(), fit.BriefReport());
    const twin::ModelFrameNodes nodes = twin::NodesInModelFrame(s, fit, m);
    twin::ObservedState st;
    st.label = path;
    st.strokes_m = models::ReadStrokes(strokes_path, m);
    st.temperature_c = s.state.temperature_c;
    st.measured_m = nodes.position_m;
    st.nodes = nodes.nodes;
    // The RMS of the rows' sigmas (exactly the common value when they are all equal, as
    // in the twin's surveys: a survey of an observation gives back its sigma bit for bit).
    double ss = 0, lo = INFINITY, hi = -INFINITY;
    for (const int i : nodes.nodes)
      ss += nodes.sigma_m[i] * nodes.sigma_m[i], any[i] = true, lo = std::min(lo, nodes.sigma_m[i]), hi = std::max(hi, nodes.sigma_m[i]);
    st.sigma_m = lo == hi ? lo : std::sqrt(ss / nodes.nodes.size());
    residuals += static_cast<long>(nodes.nodes.size());
    obs.push_back(std::move(st));
    surveys.push_back(s);
    fits.push_back(fit);
  }
  twin::ModelUpdateOptions uo;
  uo.num_threads = ResolveThreads(a.threads);
  uo.max_iterations = a.update_iterations;
  uo.compute_covariance = !a.no_covariance;
  for (int i = 0; i < n; ++i)
    if (any[i]) uo.down_cables.push_back(i);
  const long params = static_cast<long>(uo.down_cables.size()) + 4;
  if (residuals < params)
    throw std::runtime_error(fmt::format("the surveys ({}) have {} measured node targets for {} parameters: too few",
                                         fmt::join(a.measurements, ", "), residuals, params));
  spdlog::info(
      "model update from {} surveys: {} residuals, {} parameters ({} down-cable corrections, EA scale, frame offset), Huber k = {}",
      obs.size(), residuals, params, uo.down_cables.size(), a.huber_k);
  const twin::RobustModelUpdate ru = twin::RobustUpdateModel(m, obs, uo, a.huber_k, a.robust_rounds);
  const twin::ModelUpdateResult& up = ru.result;
  spdlog::info("{} ({} robust rounds, {} outliers down-weighted)", up.summary.BriefReport(), ru.rounds, ru.outliers.size());
  if (!up.summary.usable) throw std::runtime_error("the model update failed: " + up.summary.BriefReport());

  // The model folder: the parent's tables, the corrections, model.toml with [update].
  fs::create_directories(a.out);
  auto out = [&](const std::string& f) { return (fs::path(a.out) / f).string(); };
  const auto& cfg = m.config();
  toml::table root = toml::parse(cfg.text, cfg.path);
  toml::table* geometry = root["geometry"].as_table();
  if (!geometry) throw std::runtime_error(cfg.path + ": [geometry] is not a table");
  for (const auto& [key, path] :
       {std::pair<const char*, std::string>{"nodes", cfg.nodes_path}, {"actuators", cfg.actuators_path}, {"panels", cfg.panels_path}}) {
    const std::string name = fs::path(path).filename().string();
    WriteFileAtomically(out(name), ReadBytes(path));
    geometry->insert_or_assign(key, name);
  }
  std::string csv = "id,down_length_correction_m\n";
  std::string sig = "id,down_length_correction_m,sigma_m,measured_states\n";
  for (int i = 0; i < n; ++i) {
    csv += m.geometry().ids[i] + "," + models::ExactDouble(up.down_length_m[i]) + "\n";
    int k = 0;
    for (const auto& o : obs) k += std::binary_search(o.nodes.begin(), o.nodes.end(), i);
    sig += fmt::format("{},{:.6e},{},{}\n", m.geometry().ids[i], up.down_length_m[i],
                       up.down_length_sigma_m.size() ? fmt::format("{:.6e}", up.down_length_sigma_m[i]) : std::string(), k);
  }
  WriteFileAtomically(out("down_length_corrections.csv"), csv);
  WriteFileAtomically(out("down_length_uncertainty.csv"), sig);
  std::string oc = "survey,node,residual_sigma,weight\n";
  for (const auto& o : ru.outliers)
    oc += fmt::format("{},{},{:.3f},{:.4f}\n", fs::path(a.measurements[o.state]).filename().string(), m.geometry().ids[o.node],
                      o.residual_sigma, o.weight);
  WriteFileAtomically(out("outliers.csv"), oc);
  toml::array survey_list;
  for (size_t k = 0; k < surveys.size(); ++k)
    survey_list.push_back(toml::table{{"file", fs::path(a.measurements[k]).filename().string()},
                                      {"sha256", surveys[k].sha256},
                                      {"state", surveys[k].state.paraboloid ? "paraboloid" : "base_sphere"},
                                      {"temperature_c", surveys[k].state.temperature_c},
                                      {"node_targets", surveys[k].num_nodes()},
                                      {"frame", twin::SurveyFrameName(fits[k].frame)},
                                      {"frame_residual_rms_m", fits[k].rms_m},
                                      {"final_residual_rms_m", up.summary.final_rms_m[k]}});
  toml::table update{{"parent_sha256", m.hash()},
                     {"parent_name", cfg.name},
                     {"software", SoftwareVersion()},
                     {"ea_scale", up.ea_scale},
                     {"ea_scale_sigma", up.ea_scale_sigma},
                     {"down_length_corrections", "down_length_corrections.csv"},
                     {"down_length_uncertainty", "down_length_uncertainty.csv"},
                     {"non_identifiable",
                      "a down cable's unstressed length and its actuator's zero offset are not separable: each correction is their sum "
                      "dL_j + o_j (e_j . a_j); per-main-cable lengths and a frame rotation are not estimated"},
                     {"frame_offset_m", toml::array{up.reference_offset_m.x(), up.reference_offset_m.y(), up.reference_offset_m.z()}},
                     {"ceres_summary", up.summary.ceres_report},
                     {"summary", up.summary.BriefReport()},
                     {"robust_loss", fmt::format("huber, k = {} sigma, {} IRLS rounds", a.huber_k, ru.rounds)},
                     {"outliers", static_cast<int64_t>(ru.outliers.size())},
                     {"outlier_list", "outliers.csv"},
                     {"covariance", uo.compute_covariance ? "ceres::Covariance (dense SVD)" : "not computed"},
                     {"surveys", survey_list}};
  root.insert_or_assign("update", update);
  std::ostringstream text;
  text << "# updated model written by fastcal update-model from " << surveys.size() << " surveys; parent model " << cfg.name << "\n"
       << root << "\n";
  WriteFileAtomically(out("model.toml"), text.str());
  spdlog::info("wrote the updated model {} (EA scale {:.5f} +- {:.5f}, down-cable corrections RMS {:.2f} mm, {} outliers)",
               out("model.toml"), up.ea_scale, up.ea_scale_sigma, std::sqrt(up.down_length_m.squaredNorm() / n) * 1e3, ru.outliers.size());
}

}  // namespace

void RunUpdateModel(const UpdateArgs& a) {
  if (!a.measurements.empty()) return RunUpdateFromSurveys(a);
  RequireFinite("--base-temperature-c", a.base_temperature_c);
  if (a.threads < 0 || a.update_iterations < 1)
    throw std::runtime_error("--threads must be >= 0 (0: all cores) and --update-iterations >= 1");
  const models::ReflectorModel m = LoadModel(a.twin.model);
  const auto& cfg = m.config();
  if (std::string why; !models::CheckTemperature(cfg, a.base_temperature_c, &why)) throw std::runtime_error("--base-temperature-c " + why);
  const std::vector<std::vector<double>> states = ParseStates("--state", a.states, cfg);
  twin::Twin twin(m, LoadTwin(a.twin), a.twin.seed);
  fs::create_directories(a.out_dir);
  auto out = [&](const std::string& f) { return (fs::path(a.out_dir) / f).string(); };
  const studies::Section4Options so;  // the site-calibration settings of the study
  const std::vector<bool> all(m.num_nodes(), true);
  const twin::SiteCalibrationResult base = twin::SiteCalibrate(&twin, nullptr, a.base_temperature_c, m.base_strokes(), all, all, so.base);
  spdlog::info("base sphere at {} degC: {}", a.base_temperature_c, base.BriefReport());
  if (!base.converged) throw std::runtime_error("the base-sphere site calibration did not reach epsilon: " + base.message);
  json j = ReportHeader("fastcal-model-update");
  j["model"] = ModelJson(m);
  j["twin"] = TwinJson(twin, m);
  j["base_sphere"] = {{"temperature_c", a.base_temperature_c},
                      {"measured_rms_m", base.measured_rms_m.back()},
                      {"true_rms_m", base.true_rms_m.back()},
                      {"iterations", base.iterations}};
  std::vector<twin::ObservedState> obs = {twin::ObservationOf("base sphere", base, a.base_temperature_c, twin.config(), so.base.repeats)};
  j["states"] = json::array();
  for (size_t k = 0; k < states.size(); ++k)
    obs.push_back(
        SiteCalibratedState(m, &twin, "state " + a.states[k], states[k], base.strokes_m - m.base_strokes(), so.paraboloid, &j["states"]));
  twin::ModelUpdateOptions uo;
  uo.num_threads = ResolveThreads(a.threads);
  uo.max_iterations = a.update_iterations;
  twin::ModelUpdateResult up;
  j["update"] = UpdateAndReport(m, &twin, obs, uo, out, &up);
  WriteFileAtomically(out("update.json"), j.dump(1));
  spdlog::info("wrote {} and {}", out("update.json"), out("update_down_cables.csv"));
}

void AddTwinOptions(CLI::App* cmd, TwinCommandArgs* a) {
  AddTwinArgs(cmd, &a->twin);
  cmd->add_option("--out-dir", a->out_dir, "Output folder: twin_truth.csv, twin.json")->capture_default_str();
}

void AddSiteCalibrateOptions(CLI::App* cmd, SiteArgs* a) {
  AddTwinArgs(cmd, &a->twin);
  cmd->add_flag("--base-sphere", a->base_sphere, "Calibrate only the base sphere (at --temperature-c)");
  cmd->add_option("--azimuth-deg", a->azimuth_deg, "Paraboloid apex: source azimuth, from +x toward +y [deg]")->capture_default_str();
  cmd->add_option("--zenith-deg", a->zenith_deg, "Paraboloid apex: zenith angle, 0..40 [deg]")->capture_default_str();
  cmd->add_option("--temperature-c", a->temperature_c, "Temperature of the paraboloid (or of the base sphere) [degC]")
      ->capture_default_str();
  cmd->add_option("--epsilon-mm", a->epsilon_mm, "Paraboloid: measured aperture RMS to reach [mm]")->capture_default_str();
  cmd->add_option("--base-epsilon-mm", a->base_epsilon_mm, "Base sphere: measured RMS to reach [mm]")->capture_default_str();
  cmd->add_option("--repeats", a->repeats, "Paraboloid: measurements averaged per iteration")->capture_default_str();
  cmd->add_option("--base-repeats", a->base_repeats, "Base sphere: measurements averaged per iteration")->capture_default_str();
  cmd->add_option("--max-iterations", a->max_iterations, "Corrections before giving up")->capture_default_str();
  cmd->add_option("--gain", a->gain, "Fraction of the radial correction applied, (0, 1.5]")->capture_default_str();
  cmd->add_option("--out", a->out, "Recorded strokes (CSV id,stroke_m [m])")->capture_default_str();
  cmd->add_option("--report", a->report, "Report (JSON)")->capture_default_str();
  cmd->add_option("--measurements", a->measurements,
                  "One round on a survey file (docs/measurements.md) instead of the twin: --out gets the next strokes");
  cmd->add_option("--strokes", a->strokes, "With --measurements: the commanded strokes the survey measured (hash checked)");
}

void RunTwinSurvey(const TwinSurveyArgs& a) {
  RequireFinite("--azimuth-deg", a.azimuth_deg);
  RequireFinite("--zenith-deg", a.zenith_deg);
  RequireFinite("--temperature-c", a.temperature_c);
  if (a.strokes.empty()) throw std::runtime_error("--strokes (the commanded strokes file) is required");
  twin::SurveyState st;
  if (a.frame == "identity")
    st.frame = twin::SurveyFrame::kIdentity;
  else if (a.frame == "rigid")
    st.frame = twin::SurveyFrame::kRigid;
  else if (a.frame == "similarity")
    st.frame = twin::SurveyFrame::kSimilarity;
  else
    throw std::runtime_error(fmt::format("--frame '{}' is not identity, rigid or similarity", a.frame));
  if (a.repeats < 1 || a.repeats > 100) throw std::runtime_error(fmt::format("--repeats {} is outside 1..100", a.repeats));
  if (a.reference_stride < 0) throw std::runtime_error(fmt::format("--reference-stride {} must be >= 0", a.reference_stride));
  const twin::TwinConfig c = LoadTwin(a.twin);
  const models::ReflectorModel m = LoadModel(a.twin.model);
  if (a.zenith_deg < 0 || a.zenith_deg > m.config().max_zenith_deg)
    throw std::runtime_error(fmt::format("--zenith-deg {} is outside [0, {}] deg", a.zenith_deg, m.config().max_zenith_deg));
  if (std::string why; !models::CheckTemperature(m.config(), a.temperature_c, &why)) throw std::runtime_error("--temperature-c " + why);
  const Eigen::VectorXd strokes = models::ReadStrokes(a.strokes, m);
  st.paraboloid = !a.base_sphere;
  st.apex_azimuth_deg = a.azimuth_deg;
  st.apex_zenith_deg = a.zenith_deg;
  st.temperature_c = a.temperature_c;
  st.strokes_file = fs::path(a.strokes).filename().string();
  st.strokes_sha256 = twin::FileSha256(a.strokes);
  twin::Twin twin(m, c, a.twin.seed);
  const twin::TwinResponse resp = twin.Apply(strokes, a.temperature_c);
  twin::Survey s = twin::TwinSurvey(&twin, resp.positions_m, st, a.repeats,
                                    st.frame == twin::SurveyFrame::kIdentity ? 0 : a.reference_stride, a.epoch_utc, a.station);
  // The labels go into the file: check them as the reader will.
  WriteFileAtomically(a.out, twin::SurveyCsv(s, m));
  twin::ReadSurvey(a.out, m, a.strokes);
  spdlog::info("twin seed {}: wrote {} ({} node targets, {} reference targets, sigma {:.3g} mm)", a.twin.seed, a.out, s.num_nodes(),
               s.num_references(), s.rows.front().sigma_m * 1e3);
}

void AddTwinSurveyOptions(CLI::App* cmd, TwinSurveyArgs* a) {
  AddTwinArgs(cmd, &a->twin);
  cmd->add_option("--strokes", a->strokes, "Commanded strokes (CSV id,stroke_m) the twin takes")->required();
  cmd->add_flag("--base-sphere", a->base_sphere, "The state is the base sphere (else the paraboloid of --azimuth-deg/--zenith-deg)");
  cmd->add_option("--azimuth-deg", a->azimuth_deg, "Paraboloid apex: source azimuth [deg]")->capture_default_str();
  cmd->add_option("--zenith-deg", a->zenith_deg, "Paraboloid apex: zenith angle [deg]")->capture_default_str();
  cmd->add_option("--temperature-c", a->temperature_c, "Temperature of the state [degC]")->capture_default_str();
  cmd->add_option("--repeats", a->repeats, "Measurements averaged per target")->capture_default_str();
  cmd->add_option("--frame", a->frame, "Survey frame written in the header: identity, rigid or similarity")->capture_default_str();
  cmd->add_option("--reference-stride", a->reference_stride, "Every k-th actuator's lower end is a reference target (0: none)")
      ->capture_default_str();
  cmd->add_option("--epoch-utc", a->epoch_utc, "Epoch written on every row (ISO 8601 UTC)")->capture_default_str();
  cmd->add_option("--station", a->station, "Station id written on every row")->capture_default_str();
  cmd->add_option("--out", a->out, "Survey file (docs/measurements.md)")->capture_default_str();
}

void AddTwinStudyOptions(CLI::App* cmd, StudyArgs* a) {
  AddTwinArgs(cmd, &a->twin);
  cmd->add_option("--out-dir", a->out_dir, "Output folder (CSV, JSON, the two patch databases)")->capture_default_str();
  cmd->add_flag("--skip-update", a->skip_update, "Stop after section 4 (with --surveys-dir: after writing the update's states)");
  cmd->add_flag("--skip-end-to-end", a->skip_end_to_end, "Stop after the model update");
  cmd->add_option("--samples", a->samples, "End to end: random (apex, temperature) samples")->capture_default_str();
  cmd->add_option("--patch-rings", a->patch_rings, "End to end: rings of triangles of the patch around (269.29, 26.41), 1..4")
      ->capture_default_str();
  cmd->add_option("--sample-seed", a->sample_seed, "End to end: seed of the samples")->capture_default_str()->check(NonNegativeInteger());
  cmd->add_option("--temperatures-c", a->temperatures, "End to end: database temperatures, FIRST:STEP:LAST or a comma list [degC]")
      ->capture_default_str();
  AddThreadsOption(cmd, &a->threads, "the database builds and the model-update states");
  cmd->add_option("--update-iterations", a->update_iterations, "Model update: Ceres iterations")->capture_default_str();
  cmd->add_option("--extra-state", a->extra_states,
                  "Model update: another site-calibrated paraboloid 'azimuth_deg,zenith_deg,temperature_c' (repeatable)");
  cmd->add_option("--surveys-dir", a->surveys_dir,
                  "Model update: also write its states as survey files (state_K.csv, their strokes, surveys.txt) for update-model "
                  "--measurements");
}

void RunTwinOpenLoop(const TwinOpenLoopArgs& a) {
  if (a.db.empty()) throw std::runtime_error("--db (the database whose strokes the twin takes) is required");
  if (a.samples < 1) throw std::runtime_error(fmt::format("--samples {} must be >= 1", a.samples));
  const twin::TwinConfig c = LoadTwin(a.twin);
  const models::ReflectorModel m = LoadModel(a.twin.model);
  spdlog::info("opening {}", a.db);
  const std::unique_ptr<interp::Interpolator> db = interp::Interpolator::Open(a.db);
  const database::DatabaseHeader& h = db->header();
  if (h.actuator_ids != m.geometry().ids)
    throw std::runtime_error(fmt::format("--db {}: its {} actuators are not the model's ({} actuators, {}): other ids or order", a.db,
                                         h.actuator_ids.size(), m.num_nodes(), m.config().path));
  Eigen::VectorXd offset;
  if (!a.site_base_strokes.empty()) {
    offset = models::ReadStrokes(a.site_base_strokes, m) - Eigen::Map<const Eigen::VectorXd>(h.s0_m.data(), static_cast<Eigen::Index>(h.s0_m.size()));
  }
  twin::Twin twin(m, c, a.twin.seed);
  const std::vector<studies::OpenLoopArm> arms = {
      {db.get(), a.site_base_strokes.empty() ? nullptr : &offset, a.site_base_strokes.empty() ? "database" : "database + site S0"}};
  studies::OpenLoopOptions o;
  o.samples = a.samples;
  o.seed = a.sample_seed;
  const studies::OpenLoopSummary r = studies::RunOpenLoop(&twin, arms, o, [](const studies::OpenLoopSample& s, int k) {
    spdlog::info("sample {:2d}: apex ({:.2f}, {:.2f}) {:5.1f} degC: true aperture RMS {:.2f} mm", k, s.azimuth_deg, s.zenith_deg,
                 s.temperature_c, s.true_rms_m[0] * 1e3);
  });
  json j = ReportHeader("fastcal-twin-open-loop");
  j["model"] = ModelJson(m);
  j["twin"] = TwinJson(twin, m);
  j["database"] = {{"path", a.db},
                   {"model_name", h.model_name},
                   {"model_sha256", h.model_sha256},
                   {"layout_sha256", h.layout_sha256},
                   {"apexes", h.layout.points.size()},
                   {"temperatures_c", h.temperatures_c},
                   {"build_options", h.build_options_json}};
  j["options"] = {{"samples", a.samples},
                  {"sample_seed", a.sample_seed},
                  {"method", "improved"},
                  {"site_base_strokes", a.site_base_strokes.empty() ? json(nullptr) : json(a.site_base_strokes)},
                  {"site_base_strokes_sha256", a.site_base_strokes.empty() ? json(nullptr) : json(twin::FileSha256(a.site_base_strokes))}};
  j["samples"] = json::array();
  for (const auto& s : r.samples)
    j["samples"].push_back({{"azimuth_deg", s.azimuth_deg},
                            {"zenith_deg", s.zenith_deg},
                            {"temperature_c", s.temperature_c},
                            {"aperture_nodes", s.scored_nodes},
                            {"true_rms_m", s.true_rms_m[0]},
                            {"unsafe", s.unsafe[0]}});
  j["true_rms_m"] = {{"mean", r.mean_rms_m[0]}, {"median", r.median_rms_m[0]}, {"max", r.max_rms_m[0]}};
  j["time_s"] = r.time_s;
  WriteFileAtomically(a.out, j.dump(1));
  spdlog::info("{}", r.BriefReport(arms));
  spdlog::info("open loop over {} samples: true aperture RMS {:.2f} mm mean ({:.2f} max); wrote {}", r.samples.size(),
               r.mean_rms_m[0] * 1e3, r.max_rms_m[0] * 1e3, a.out);
}

void AddTwinOpenLoopOptions(CLI::App* cmd, TwinOpenLoopArgs* a) {
  AddTwinArgs(cmd, &a->twin);
  cmd->add_option("--db", a->db, "Database (HDF5) whose interpolated strokes the twin takes")->required();
  cmd->add_option("--samples", a->samples, "Random (apex, temperature) samples in the database's layout and temperature range")
      ->capture_default_str();
  cmd->add_option("--sample-seed", a->sample_seed, "Seed of the samples (twin-study's --sample-seed)")
      ->capture_default_str()
      ->check(NonNegativeInteger());
  cmd->add_option("--site-base-strokes", a->site_base_strokes,
                  "Site-calibrated base sphere (CSV id,stroke_m): add S_site - S0 of the database to every query (a nominal database)");
  cmd->add_option("--out", a->out, "Report (JSON, format fastcal-twin-open-loop)")->capture_default_str();
}

void AddUpdateModelOptions(CLI::App* cmd, UpdateArgs* a) {
  AddTwinArgs(cmd, &a->twin);
  cmd->add_option("--state", a->states,
                  "A site-calibrated paraboloid 'azimuth_deg,zenith_deg,temperature_c' [deg, deg, degC] (repeatable)");
  cmd->add_option("--base-temperature-c", a->base_temperature_c, "Temperature of the base-sphere calibration [degC]")
      ->capture_default_str();
  AddThreadsOption(cmd, &a->threads, "the model-update states");
  cmd->add_option("--update-iterations", a->update_iterations, "Ceres iterations")->capture_default_str();
  cmd->add_option("--out-dir", a->out_dir, "Output folder: update.json, update_down_cables.csv")->capture_default_str();
  cmd->add_option("--measurements", a->measurements,
                  "Survey files (docs/measurements.md) instead of the twin; each names its commanded strokes file beside it");
  cmd->add_option("--out", a->out, "With --measurements: the updated model's folder (model.toml and its tables)");
  cmd->add_option("--huber-k", a->huber_k, "With --measurements: Huber loss threshold [sigma]")->capture_default_str();
  cmd->add_option("--robust-rounds", a->robust_rounds, "With --measurements: reweighted updates at most")->capture_default_str();
  cmd->add_flag("--no-covariance", a->no_covariance, "With --measurements: skip ceres::Covariance (dense SVD, slow for 2226 parameters)");
}

}  // namespace fastcal::app
