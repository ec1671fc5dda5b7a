#include "app/model_commands.h"

#include "app/common.h"
#include "fem/ccx/ccx_deck.h"
#include "fem/equilibrium.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace fastcal::app {

using nlohmann::json;

namespace {

json Vec(const fem::Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

std::string EndName(const models::ReflectorModel& m, int end) {
  if (fem::IsAnchorEnd(end)) return "actuator:" + m.geometry().ids[fem::AnchorOfEnd(end)];
  if (end < m.num_nodes()) return m.geometry().ids[end];
  return fmt::format("ear:{}", end - m.num_nodes());
}

struct Range {
  double lo = INFINITY, hi = -INFINITY;
  void Add(double v) { lo = std::min(lo, v), hi = std::max(hi, v); }
};

// Tension and stress ranges by cable family.
json CableRanges(const models::ReflectorModel& m, const std::vector<double>& tension_n) {
  Range main_s, boundary_s, down_t;
  const auto& cables = m.structure().cables;
  for (size_t k = 0; k < cables.size(); ++k) {
    const double area = cables[k].ea_n / m.config().e_pa;
    switch (cables[k].kind) {
      case fem::CableKind::kMain:
        main_s.Add(tension_n[k] / area);
        break;
      case fem::CableKind::kBoundary:
        boundary_s.Add(tension_n[k] / area);
        break;
      case fem::CableKind::kDown:
        down_t.Add(tension_n[k]);
        break;
    }
  }
  return {{"main_stress_mpa", {main_s.lo * 1e-6, main_s.hi * 1e-6}},
          {"boundary_stress_mpa", {boundary_s.lo * 1e-6, boundary_s.hi * 1e-6}},
          {"down_tension_kn", {down_t.lo * 1e-3, down_t.hi * 1e-3}}};
}

json EquilibriumJson(const fem::EquilibriumSummary& s) {
  return {{"converged", s.converged},
          {"message", s.message},
          {"iterations", s.iterations},
          {"load_steps", s.load_steps},
          {"factorizations", s.factorizations},
          {"cg_iterations", s.cg_iterations},
          {"initial_residual_n", s.initial_residual_n},
          {"final_residual_n", s.final_residual_n},
          {"slack_cables", s.slack_cables},
          {"time_s", s.time_s}};
}

}  // namespace

void RunFormFind(const FormFindArgs& a) {
  const std::string& model_path = a.model;
  const std::string& out = a.out;
  const std::string& strokes_out = a.strokes_out;
  const models::ReflectorModel m = LoadModel(model_path);
  const auto& s = m.structure();
  const auto& ff = m.form_finding_summary();
  json j = ReportHeader("fastcal-base-state");
  j["version"] = 1;
  j["model"] = ModelJson(m);
  j["reference_temperature_c"] = m.config().reference_temperature_c;
  j["form_finding"] = {{"converged", ff.converged},
                       {"message", ff.message},
                       {"ceres", ff.ceres_report},
                       {"max_imbalance_n", ff.max_imbalance_n},
                       {"at_lower_bound", ff.at_lower_bound},
                       {"at_upper_bound", ff.at_upper_bound},
                       {"time_s", ff.time_s}};
  j["ranges"] = CableRanges(m, m.base_tensions());
  j["units"] = {{"length", "m"}, {"force", "N"}, {"ea", "N"}};
  json cables = json::array();
  const fem::LoadCase base = m.BaseLoadCase();
  for (size_t k = 0; k < s.cables.size(); ++k) {
    const auto& c = s.cables[k];
    const fem::Vec3 xa = s.nodes[c.end_a].position_m;
    const fem::Vec3 xb = fem::IsAnchorEnd(c.end_b) ? base.anchors_m[fem::AnchorOfEnd(c.end_b)] : s.nodes[c.end_b].position_m;
    cables.push_back({{"index", k},
                      {"kind", fem::CableKindName(c.kind)},
                      {"end_a", EndName(m, c.end_a)},
                      {"end_b", EndName(m, c.end_b)},
                      {"length_m", (xb - xa).norm()},
                      {"tension_n", m.base_tensions()[k]},
                      {"ea_n", c.ea_n},
                      {"unstressed_length_m", c.unstressed_length_m}});
  }
  j["cables"] = std::move(cables);
  json acts = json::array();
  for (int i = 0; i < m.num_nodes(); ++i)
    acts.push_back({{"id", m.geometry().ids[i]}, {"s0_m", m.base_strokes()[i]}, {"down_tension_n", m.base_tensions()[m.down_begin() + i]}});
  j["actuators"] = std::move(acts);
  WriteFileAtomically(out, j.dump(1));
  spdlog::info("wrote the base state to {}", out);
  if (!strokes_out.empty()) {
    WriteFileAtomically(strokes_out, models::StrokesCsv(m.base_strokes(), m));
    spdlog::info("wrote S0 to {}", strokes_out);
  }
}

void RunSolve(const SolveArgs& a) {
  const std::string& model_path = a.model;
  const std::string& strokes_path = a.strokes;
  const double temperature_c = a.temperature_c;
  const std::string& out = a.out;
  const bool fixed_ear_plates = a.fixed_ear_plates;
  RequireFinite("--temperature-c", temperature_c);
  CheckOutputPath("--out", out, {model_path, strokes_path}, {{}, "\"format\": \"fastcal-"}, a.overwrite);
  const models::ReflectorModel m = LoadModel(model_path, fixed_ear_plates);
  const auto& c = m.config();
  if (std::string why; !models::CheckTemperature(c, temperature_c, &why)) throw std::runtime_error("--temperature-c " + why);
  const Eigen::VectorXd strokes = strokes_path.empty() ? m.base_strokes() : models::ReadStrokes(strokes_path, m);
  const auto& s = m.structure();
  fem::EquilibriumSolver solver(s);
  fem::State st;
  const fem::LoadCase base = m.BaseLoadCase();
  const fem::LoadCase target = m.MakeLoadCase(strokes, temperature_c);
  const fem::EquilibriumSummary sum = solver.Solve(base, target, &st);
  spdlog::info("{}", sum.BriefReport());
  const auto cr = fem::CableResponses(s, target, st);
  std::vector<double> tension(cr.size());
  for (size_t k = 0; k < cr.size(); ++k) tension[k] = cr[k].tension_n;

  json j = ReportHeader("fastcal-solve-results");
  j["version"] = 1;
  j["model"] = ModelJson(m);
  j["ring_girder"] = c.ring == models::RingModel::kFrame ? "frame" : "fixed";
  j["temperature_c"] = temperature_c;
  j["reference_temperature_c"] = c.reference_temperature_c;
  j["summary"] = EquilibriumJson(sum);
  j["ranges"] = CableRanges(m, tension);
  j["units"] = {{"position", "m"}, {"force", "N"}, {"ea", "N"}, {"length", "m"}, {"stroke", "m"}};
  json nodes = json::array();
  for (size_t i = 0; i < s.nodes.size(); ++i) {
    const bool net = static_cast<int>(i) < m.num_nodes();
    nodes.push_back({{"index", i},
                     {"id", EndName(m, static_cast<int>(i))},
                     {"kind", net ? "net" : "ear_plate"},
                     {"position_m", Vec(st.Position(s, static_cast<int>(i)))},
                     {"reference_m", Vec(s.nodes[i].position_m)},
                     {"load_n", Vec(s.loads_n[i])}});
  }
  j["nodes"] = std::move(nodes);
  json cables = json::array();
  for (size_t k = 0; k < s.cables.size(); ++k) {
    const auto& e = s.cables[k];
    const fem::Vec3 xa = st.Position(s, e.end_a);
    const fem::Vec3 xb = fem::IsAnchorEnd(e.end_b) ? target.anchors_m[fem::AnchorOfEnd(e.end_b)] : st.Position(s, e.end_b);
    cables.push_back({{"index", k},
                      {"kind", fem::CableKindName(e.kind)},
                      {"end_a", EndName(m, e.end_a)},
                      {"end_b", EndName(m, e.end_b)},
                      {"end_a_m", Vec(xa)},
                      {"end_b_m", Vec(xb)},
                      {"ea_n", e.ea_n},
                      {"unstressed_length_m", fem::UnstressedLengthAt(e, temperature_c, s.reference_temperature_c)},
                      {"length_m", cr[k].length_m},
                      {"tension_n", cr[k].tension_n},
                      {"slack", cr[k].slack}});
  }
  j["cables"] = std::move(cables);
  json acts = json::array();
  for (int i = 0; i < m.num_nodes(); ++i)
    acts.push_back(
        {{"id", m.geometry().ids[i]}, {"stroke_m", strokes[i]}, {"axis", Vec(m.actuator_axis(i))}, {"top_m", Vec(target.anchors_m[i])}});
  j["actuators"] = std::move(acts);
  WriteFileAtomically(out, j.dump(1));
  spdlog::info("wrote {}", out);
  if (!sum.converged)
    throw std::runtime_error(fmt::format("the solve did not converge ({}); {} holds the last state and says so", sum.message, out));
}

void RunModelInfo(const ModelInfoArgs& a) {
  const std::string& model_path = a.model;
  const bool as_json = a.as_json;
  const models::ReflectorModel m = LoadModel(model_path);
  const auto& s = m.structure();
  const auto& c = m.config();
  double disc = m.num_nodes() * c.node_disc_mass_kg * c.gravity_m_s2;
  const double cable_weight = m.total_weight_n() - m.panel_weight_n() - disc;
  const auto ranges = CableRanges(m, m.base_tensions());
  double s0_lo = m.base_strokes().minCoeff(), s0_hi = m.base_strokes().maxCoeff();
  json j = {{"format", "fastcal-model-info"},
            {"format_version", 1},
            {"model", ModelJson(m)},
            {"nodes", m.num_nodes()},
            {"main_cables", m.main_end() - m.main_begin()},
            {"boundary_cables", m.boundary_end() - m.boundary_begin()},
            {"down_cables", m.down_end() - m.down_begin()},
            {"panels", m.geometry().panels.size()},
            {"ear_plates", m.num_ear_plates()},
            {"ring_girder", c.ring == models::RingModel::kFrame ? "frame" : "fixed"},
            {"ring_beams", s.beams.size()},
            {"pillars", s.springs.size()},
            {"free_dofs", s.num_free_dofs()},
            {"gravity_load_kn",
             {{"total", m.total_weight_n() * 1e-3},
              {"panels", m.panel_weight_n() * 1e-3},
              {"node_discs", disc * 1e-3},
              {"cables", cable_weight * 1e-3}}},
            {"mass_t", m.total_weight_n() / c.gravity_m_s2 * 1e-3},
            {"base_state", ranges},
            {"s0_m", {s0_lo, s0_hi}},
            {"form_finding", m.form_finding_summary().BriefReport()}};
  if (as_json) {
    fmt::print("{}\n", j.dump(2));
    return;
  }
  fmt::print("model        {}\n             {}\n             sha256 {}\n", c.name, c.path, m.hash());
  fmt::print("nodes        {} net nodes, {} panels, {} ear plates\n", m.num_nodes(), m.geometry().panels.size(), m.num_ear_plates());
  fmt::print("cables       {} main, {} boundary, {} down-tied\n", m.main_end(), m.num_ear_plates(), m.num_nodes());
  fmt::print("ring girder  {} ({} beams, {} pillars)\n", j["ring_girder"].get<std::string>(), s.beams.size(), s.springs.size());
  fmt::print("DOFs         {} free\n", s.num_free_dofs());
  fmt::print("gravity      {:.1f} kN total: panels {:.1f} kN, node discs {:.1f} kN, cables {:.1f} kN ({:.1f} t)\n",
             m.total_weight_n() * 1e-3, m.panel_weight_n() * 1e-3, disc * 1e-3, cable_weight * 1e-3,
             m.total_weight_n() / c.gravity_m_s2 * 1e-3);
  fmt::print("base state   main-cable stress {:.1f} .. {:.1f} MPa\n", ranges["main_stress_mpa"][0].get<double>(),
             ranges["main_stress_mpa"][1].get<double>());
  fmt::print("             boundary-cable stress {:.1f} .. {:.1f} MPa\n", ranges["boundary_stress_mpa"][0].get<double>(),
             ranges["boundary_stress_mpa"][1].get<double>());
  fmt::print("             down-cable tension {:.2f} .. {:.2f} kN\n", ranges["down_tension_kn"][0].get<double>(),
             ranges["down_tension_kn"][1].get<double>());
  fmt::print("             S0 {:.4f} .. {:.4f} m\n", s0_lo, s0_hi);
  fmt::print("{}\n", m.form_finding_summary().BriefReport());
}

void RunExportCcx(const ExportCcxArgs& a) {
  const std::string& model_path = a.model;
  const std::string& strokes_path = a.strokes;
  const double temperature_c = a.temperature_c;
  const std::string& out = a.out;
  const double tolerance = a.ccx_tolerance;
  RequireFinite("--temperature-c", temperature_c);
  // The flag's name, not CcxDeckOptions::residual_tolerance's, and before form-finding.
  if (!(tolerance > 0 && tolerance < 1))
    throw std::runtime_error(fmt::format("--ccx-tolerance {} must be in (0, 1) (relative to ccx's mean nodal force)", tolerance));
  const models::ReflectorModel m = LoadModel(model_path, /*fixed_ear_plates=*/true);
  const Eigen::VectorXd strokes = strokes_path.empty() ? m.base_strokes() : models::ReadStrokes(strokes_path, m);
  ccx::CcxDeckOptions o;
  o.residual_tolerance = tolerance;
  std::ostringstream deck;
  ccx::WriteCcxDeck(m.structure(), m.MakeLoadCase(strokes, temperature_c), o, deck);
  WriteFileAtomically(out, deck.str());
  spdlog::info("wrote the CalculiX deck {} (ear plates fixed); run: ccx -i {}", out,
               out.size() > 4 && out.substr(out.size() - 4) == ".inp" ? out.substr(0, out.size() - 4) : out);
}

void AddFormFindOptions(CLI::App* cmd, FormFindArgs* a) {
  AddModelOption(cmd, &a->model);
  cmd->add_option("--out", a->out, "Base state (JSON: per cable tension [N], EA [N], lengths [m]; per actuator S0 [m])")
      ->capture_default_str();
  cmd->add_option("--strokes-out", a->strokes_out, "Also write S0 as a stroke table (CSV id,stroke_m [m])");
}

void AddSolveOptions(CLI::App* cmd, SolveArgs* a) {
  AddModelOption(cmd, &a->model);
  cmd->add_option("--strokes", a->strokes, "Stroke table (CSV id,stroke_m [m], positive toward the centre); default S0");
  cmd->add_option("--temperature-c", a->temperature_c, "Uniform temperature [degC]")->capture_default_str();
  cmd->add_option("--out", a->out, "Results (JSON; layout in docs/results-format.md)")->capture_default_str();
  cmd->add_flag("--overwrite", a->overwrite, "Replace an existing --out that is not a solve output");
  cmd->add_flag("--fixed-ear-plates", a->fixed_ear_plates, "Hold the ear plates fixed instead of the ring-girder frame");
}

void AddModelInfoOptions(CLI::App* cmd, ModelInfoArgs* a) {
  AddModelOption(cmd, &a->model);
  cmd->add_flag("--json", a->as_json, "Print JSON instead of text");
}

void AddExportCcxOptions(CLI::App* cmd, ExportCcxArgs* a) {
  AddModelOption(cmd, &a->model);
  cmd->add_option("--strokes", a->strokes, "Stroke table (CSV id,stroke_m [m]); default S0");
  cmd->add_option("--temperature-c", a->temperature_c, "Uniform temperature [degC]")->capture_default_str();
  cmd->add_option("--ccx-tolerance", a->ccx_tolerance, "ccx residual criterion, relative to its mean nodal force [1]")
      ->capture_default_str();
  cmd->add_option("--out", a->out, "Deck file (.inp)")->capture_default_str();
}

}  // namespace fastcal::app
