#include "models/reflector_model.h"

#include "fem/assembler.h"
#include "models/csv.h"
#include "util/file.h"
#include "util/install_dirs.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::models {

std::string DefaultModelPath() {
  if (const char* env = std::getenv("FASTCAL_MODEL"); env && *env) return env;
  if (const char* dir = std::getenv("FASTCAL_MODEL_DIR"); dir && *dir) return std::string(dir) + "/model.toml";
  return util::DataDir() + "/models/fast/model.toml";
}

std::string DefaultModelLookup() {
  if (const char* env = std::getenv("FASTCAL_MODEL"); env && *env)
    return fmt::format("the default model comes from FASTCAL_MODEL={}; give --model or fix FASTCAL_MODEL", env);
  if (const char* dir = std::getenv("FASTCAL_MODEL_DIR"); dir && *dir)
    return fmt::format(
        "FASTCAL_MODEL_DIR={} holds no readable model.toml; point it at a model folder (e.g. <prefix>/share/fastcal/models/fast) or give --model",
        dir);
  const std::string program = util::ProgramPath();
  return fmt::format(
      "the bundled model is looked for relative to the program ({} -> {}/models/fast), and that install has no model data; "
      "reinstall with `cmake --install`, set FASTCAL_MODEL_DIR to a model folder, or give --model",
      program.empty() ? "unknown" : program, util::DataDir());
}

bool LoadOptions::Check(std::string* why) const {
  std::string w;
  if (form_find && !form_finding.Check(&w)) {
    if (why) *why = "form_finding: " + w;
    return false;
  }
  return true;
}

ReflectorModel ReflectorModel::Load(const std::string& path, const fem::FormFindingOptions& ff) {
  LoadOptions o;
  o.form_finding = ff;
  return Load(path, o);
}

ReflectorModel ReflectorModel::Load(const std::string& path, const LoadOptions& options) {
  if (std::string why; !options.Check(&why)) throw std::invalid_argument(fmt::format("{}: LoadOptions: {}", path, why));
  return FromConfig(LoadModelConfig(path), options);
}

ReflectorModel ReflectorModel::FromConfig(ModelConfig config, const fem::FormFindingOptions& ff) {
  LoadOptions o;
  o.form_finding = ff;
  return FromConfig(std::move(config), o);
}

ReflectorModel ReflectorModel::FromConfig(ModelConfig config, const LoadOptions& options) {
  if (std::string why; !options.Check(&why)) throw std::invalid_argument(fmt::format("{}: LoadOptions: {}", config.path, why));
  ReflectorModel m;
  m.config_ = std::move(config);
  m.geometry_ = LoadGeometry(m.config_);
  std::string bytes = m.config_.text + "\n--nodes--\n" + util::ReadFile(m.config_.nodes_path) + "\n--actuators--\n" +
                      util::ReadFile(m.config_.actuators_path) + "\n--panels--\n" + util::ReadFile(m.config_.panels_path);
  if (!m.config_.update_down_length_path.empty()) bytes += "\n--down_length_corrections--\n" + util::ReadFile(m.config_.update_down_length_path);
  // A ring model other than the file's (--fixed-ear-plates) is another model: another hash.
  if (m.config_.ring != m.config_.ring_in_file)
    bytes += std::string("\n--ring_girder.model override--\n") + (m.config_.ring == RingModel::kFixed ? "fixed" : "frame");
  m.hash_ = util::Sha256Hex(bytes);
  m.Build();
  if (options.form_find) {
    m.FormFind(options.form_finding);
    m.has_base_state_ = true;
    if (m.config_.has_update) m.ApplyUpdate();
  }
  return m;
}

void ReflectorModel::ThrowNoBaseState(const char* what) const {
  throw std::logic_error(
      fmt::format("{}: {}() needs the form-found base state, but the model was loaded with "
                  "LoadOptions::form_find = false",
                  config_.path, what));
}

void ReflectorModel::Build() {
  const ModelConfig& c = config_;
  const Geometry& g = geometry_;
  const int n = num_nodes(), nb = num_ear_plates();
  fem::Structure& s = structure_;
  s.reference_temperature_c = c.reference_temperature_c;
  s.nodes.assign(n + nb, fem::Node{});
  for (int i = 0; i < n; ++i) s.nodes[i].position_m = g.nodes_m[i];
  const double ear_z = -std::sqrt(c.sphere_radius_m * c.sphere_radius_m - c.ear_plate_radius_m * c.ear_plate_radius_m);
  std::vector<double> ear_azimuth(nb);
  for (int k = 0; k < nb; ++k) {
    const Vec3& x = g.nodes_m[g.boundary_nodes[k]];
    ear_azimuth[k] = std::atan2(x.y(), x.x());
    fem::Node& e = s.nodes[n + k];
    e.position_m = Vec3(c.ear_plate_radius_m * std::cos(ear_azimuth[k]), c.ear_plate_radius_m * std::sin(ear_azimuth[k]), ear_z);
    if (c.ring == RingModel::kFrame) {
      e.has_rotations = true;
    } else {
      e.fixed[0] = e.fixed[1] = e.fixed[2] = true;
    }
  }
  if (c.ring == RingModel::kFrame) {
    for (int k = 0; k < nb; ++k) {
      fem::Beam b;
      b.node_i = n + k;
      b.node_j = n + (k + 1) % nb;
      b.e_pa = c.ring_e_pa;
      b.g_pa = c.ring_g_pa;
      b.area_m2 = c.ring_area_m2;
      b.i_z_m4 = c.ring_i_vertical_m4;  // bending in the vertical plane (local x-z)
      b.i_y_m4 = c.ring_i_lateral_m4;   // bending in the horizontal plane (local x-y)
      b.j_m4 = c.ring_torsion_m4;
      b.alpha_per_k = c.alpha_per_k;
      b.up = Vec3::UnitZ();
      s.beams.push_back(b);
    }
    // Pillars: at the ear plate nearest to each of pillar_count equally spaced azimuths.
    std::vector<bool> used(nb, false);
    for (int p = 0; p < c.pillar_count; ++p) {
      const double az = ear_azimuth[0] + 2 * M_PI * p / c.pillar_count;
      int best = -1;
      double best_d = 1e9;
      for (int k = 0; k < nb; ++k) {
        double d = std::abs(std::remainder(ear_azimuth[k] - az, 2 * M_PI));
        if (!used[k] && d < best_d) best_d = d, best = k;
      }
      if (best < 0) throw std::runtime_error(fmt::format("{}: pillars.count = {} exceeds the {} ear plates", c.path, c.pillar_count, nb));
      used[best] = true;
      fem::Node& e = s.nodes[n + best];
      e.fixed[2] = true;  // vertical support
      const Vec3 radial(std::cos(ear_azimuth[best]), std::sin(ear_azimuth[best]), 0);
      const Vec3 tangential(-radial.y(), radial.x(), 0);
      fem::Spring sp;
      sp.node = n + best;
      sp.k_n_per_m =
          c.pillar_radial_n_per_m * radial * radial.transpose() + c.pillar_tangential_n_per_m * tangential * tangential.transpose();
      s.springs.push_back(sp);
    }
  }
  // Cables; unstressed lengths are set by form-finding.
  const double g_acc = c.gravity_m_s2;
  s.loads_n.assign(n + nb, Vec3::Zero());
  auto add_cable = [&](int a, int b, double area, fem::CableKind kind, const Vec3& xb) {
    fem::Cable cab{a, b, c.e_pa * area, 1.0, c.alpha_per_k, kind};
    const double len = (xb - s.nodes[a].position_m).norm();
    cab.unstressed_length_m = len;
    s.cables.push_back(cab);
    if (c.cable_self_weight) {
      const double w = c.density_kg_m3 * area * len * g_acc;
      total_weight_n_ += w;
      s.loads_n[a].z() -= 0.5 * w;
      if (!fem::IsAnchorEnd(b)) s.loads_n[b].z() -= 0.5 * w;  // the actuator carries the other half
    }
  };
  for (const auto& e : g.main_cables) add_cable(e[0], e[1], c.main_area_m2, fem::CableKind::kMain, g.nodes_m[e[1]]);
  for (int k = 0; k < nb; ++k)
    add_cable(g.boundary_nodes[k], n + k, c.boundary_area_m2, fem::CableKind::kBoundary, s.nodes[n + k].position_m);
  axis_.resize(n);
  for (int i = 0; i < n; ++i) {
    axis_[i] = (g.actuator_upper_m[i] - g.actuator_lower_m[i]).normalized();
    add_cable(i, fem::AnchorEnd(i), c.down_area_m2, fem::CableKind::kDown, g.actuator_upper_m[i]);
  }
  s.num_anchors = n;
  // Panels by tributary area (a third of each flat panel to each vertex), node discs.
  for (const auto& p : g.panels) {
    const double area = 0.5 * (g.nodes_m[p[1]] - g.nodes_m[p[0]]).cross(g.nodes_m[p[2]] - g.nodes_m[p[0]]).norm();
    const double w = c.panel_areal_mass_kg_m2 * area * g_acc;
    panel_weight_n_ += w;
    for (int j = 0; j < 3; ++j) s.loads_n[p[j]].z() -= w / 3;
  }
  for (int i = 0; i < n; ++i) s.loads_n[i].z() -= c.node_disc_mass_kg * g_acc;
  total_weight_n_ += panel_weight_n_ + n * c.node_disc_mass_kg * g_acc;
  s.Finalize();
  s0_ = Eigen::VectorXd::Zero(n);
}

std::vector<Vec3> ReflectorModel::Anchors(const Eigen::VectorXd& strokes) const {
  const int n = num_nodes();
  if (strokes.size() != n) throw std::invalid_argument(fmt::format("strokes: {} values for {} actuators", strokes.size(), n));
  std::vector<Vec3> a(n);
  for (int i = 0; i < n; ++i) a[i] = geometry_.actuator_upper_m[i] + strokes[i] * axis_[i];
  return a;
}

fem::LoadCase ReflectorModel::MakeLoadCase(const Eigen::VectorXd& strokes, double temperature_c) const {
  fem::LoadCase lc;
  lc.temperature_c = temperature_c;
  lc.anchors_m = Anchors(strokes);
  return lc;
}

void ReflectorModel::FormFind(const fem::FormFindingOptions& ff) {
  const ModelConfig& c = config_;
  const int n = num_nodes();
  fem::Structure& s = structure_;
  const size_t nc = s.cables.size();
  fem::FormFindingProblem pb;
  pb.target_n.resize(nc);
  pb.weight.resize(nc);
  pb.min_n.resize(nc);
  pb.max_n.resize(nc);
  for (size_t k = 0; k < nc; ++k) {
    const fem::Cable& cab = s.cables[k];
    const double area = cab.ea_n / c.e_pa;
    switch (cab.kind) {
      case fem::CableKind::kMain:
        pb.target_n[k] = c.main_design_stress_pa * area, pb.weight[k] = 1.0;
        pb.min_n[k] = c.main_min_stress_pa * area, pb.max_n[k] = c.main_allowable_stress_pa * area;
        break;
      case fem::CableKind::kBoundary:
        pb.target_n[k] = c.boundary_design_stress_pa * area, pb.weight[k] = 1.0;
        pb.min_n[k] = c.boundary_min_stress_pa * area, pb.max_n[k] = c.boundary_allowable_stress_pa * area;
        break;
      case fem::CableKind::kDown:
        pb.target_n[k] = c.down_design_tension_n, pb.weight[k] = 1.0;
        pb.min_n[k] = c.down_min_tension_n, pb.max_n[k] = c.down_max_tension_n;
        break;
    }
  }
  pb.enforce_node.assign(s.nodes.size(), false);
  for (int i = 0; i < n; ++i) pb.enforce_node[i] = true;

  // The down-cable geometry depends on S0 (for the off-radial ones): iterate to a fixed point.
  const int max_rounds = 8;
  double change = INFINITY;
  for (int round = 0; round < max_rounds && change > 1e-12; ++round) {
    const fem::LoadCase lc = MakeLoadCase(s0_, c.reference_temperature_c);
    pb.initial_n = base_tensions_;  // empty in the first round
    base_tensions_ = fem::FindForm(s, lc, pb, ff, &ff_summary_);
    if (!ff_summary_.converged) throw std::runtime_error(fmt::format("{}: form-finding failed: {}", c.path, ff_summary_.BriefReport()));
    change = 0;
    for (size_t k = 0; k < nc; ++k) {
      fem::Cable& cab = s.cables[k];
      const double t = base_tensions_[k];
      if (cab.kind != fem::CableKind::kDown) {
        const Vec3 xb = s.nodes[cab.end_b].position_m;
        cab.unstressed_length_m = (xb - s.nodes[cab.end_a].position_m).norm() / (1 + t / cab.ea_n);
        continue;
      }
      const int i = cab.end_a;
      if (c.down_length == DownLength::kTension) {
        cab.unstressed_length_m = (lc.anchors_m[i] - s.nodes[i].position_m).norm() / (1 + t / cab.ea_n);
        continue;
      }
      // Fabricated to the data length; the actuator takes up the stretch:
      // |d - s a| = L0 (1 + N/EA) with d = node - top.
      const Vec3 d = s.nodes[i].position_m - geometry_.actuator_upper_m[i];
      cab.unstressed_length_m = d.norm();
      const double lt = cab.unstressed_length_m * (1 + t / cab.ea_n);
      const double da = d.dot(axis_[i]);
      const double disc = da * da - d.squaredNorm() + lt * lt;
      const double stroke = da - std::sqrt(disc);
      change = std::max(change, std::abs(stroke - s0_[i]));
      s0_[i] = stroke;
    }
  }
  if (!(change <= 1e-9)) {
    // Name the cause: the down cables' elastic stretch that the actuators must take up.
    double max_strain = 0, max_s0 = 0;
    int worst = 0;
    for (size_t k = 0; k < nc; ++k)
      if (s.cables[k].kind == fem::CableKind::kDown) max_strain = std::max(max_strain, base_tensions_[k] / s.cables[k].ea_n);
    for (int i = 0; i < n; ++i)
      if (!(std::abs(s0_[i]) <= max_s0)) max_s0 = std::abs(s0_[i]), worst = i;
    throw std::runtime_error(fmt::format(
        "{}: the base strokes S0 (the actuators taking up the down cables' elastic stretch at the form-found tensions) did not "
        "settle in {} rounds (last change {:.3g} m; largest |S0| {:.3g} m at node '{}', actuator range [{}, {}] m): the down cables "
        "stretch up to {:.3g} % (EA = down_cable.area x steel.youngs_modulus = {:.4g} N): the cables are too soft to hold the "
        "sphere with these tensions (stiffer cables, lower down_cable tensions, or down_cable.unstressed_length = \"tension\")",
        c.path, max_rounds, change, max_s0, geometry_.ids[worst], c.stroke_min_m, c.stroke_max_m, 100 * max_strain,
        c.down_area_m2 * c.e_pa));
  }
  for (int i = 0; i < n; ++i)
    if (s0_[i] < c.stroke_min_m || s0_[i] > c.stroke_max_m)
      throw std::runtime_error(
          fmt::format("{}: base stroke of actuator '{}' is {:.4f} m, outside the actuator range", c.path, geometry_.ids[i], s0_[i]));
  // The ring girder's self-stress: the erected frame sits at its design geometry
  // under the base-state boundary-cable forces.
  {
    const fem::Assembler assembler(s);
    Eigen::VectorXd r;
    const Eigen::VectorXd u0 = Eigen::VectorXd::Zero(s.num_free_dofs());
    assembler.Evaluate(MakeLoadCase(s0_, c.reference_temperature_c), u0, &r, nullptr);
    for (size_t node = n; node < s.nodes.size(); ++node)
      for (int k = 0; k < 6; ++k)
        if (const int d = s.Dof(static_cast<int>(node), k); d >= 0) s.initial_forces[node][k] = -r[d];
  }
}

ReflectorModel ReflectorModel::WithCableProperties(const std::vector<double>& l0, const std::vector<double>& ea,
                                                   const std::string& tag) const {
  const size_t nc = structure_.cables.size();
  if (l0.size() != nc || ea.size() != nc)
    throw std::invalid_argument(fmt::format("cable properties: {} lengths and {} stiffnesses for {} cables", l0.size(), ea.size(), nc));
  ReflectorModel m = *this;
  std::string bytes = hash_ + "\n" + tag + "\n";
  for (size_t k = 0; k < nc; ++k) {
    if (!(std::isfinite(l0[k]) && l0[k] > 0 && std::isfinite(ea[k]) && ea[k] > 0))
      throw std::invalid_argument(fmt::format("cable {}: unstressed length {} m and EA {} N must be finite and > 0", k, l0[k], ea[k]));
    m.structure_.cables[k].unstressed_length_m = l0[k];
    m.structure_.cables[k].ea_n = ea[k];
    bytes += ExactDouble(l0[k]) + "," + ExactDouble(ea[k]) + "\n";
  }
  m.hash_ = util::Sha256Hex(bytes);
  return m;
}

void ReflectorModel::ApplyUpdate() {
  const ModelConfig& c = config_;
  const int n = num_nodes();
  std::vector<double> dl(n, 0.0);
  if (!c.update_down_length_path.empty()) {
    const CsvTable t = CsvTable::Read(c.update_down_length_path, {"id", "down_length_correction_m"});
    std::vector<bool> seen(n, false);
    for (size_t k = 0; k < t.rows.size(); ++k) {
      const auto it = geometry_.index.find(t.rows[k][0]);
      if (it == geometry_.index.end())
        throw std::runtime_error(fmt::format("{}: line {}: unknown actuator id '{}'", t.path, t.line[k], t.rows[k][0]));
      if (seen[it->second])
        throw std::runtime_error(fmt::format("{}: line {}: actuator '{}' appears twice", t.path, t.line[k], t.rows[k][0]));
      seen[it->second] = true;
      dl[it->second] = t.Number(k, 1);
      if (std::abs(dl[it->second]) > 0.5)
        throw std::runtime_error(fmt::format("{}: line {}: correction {} m is beyond 0.5 m", t.path, t.line[k], dl[it->second]));
    }
    for (int i = 0; i < n; ++i)
      if (!seen[i]) throw std::runtime_error(fmt::format("{}: no correction for actuator '{}'", t.path, geometry_.ids[i]));
  }
  // The arithmetic of twin::ApplyDeviations (same order: bit-identical cables).
  for (size_t k = 0; k < structure_.cables.size(); ++k) structure_.cables[k].ea_n *= c.update_ea_scale;
  for (int i = 0; i < n; ++i) structure_.cables[down_begin() + i].unstressed_length_m += dl[i];
}

Eigen::VectorXd ReadStrokes(const std::string& path, const ReflectorModel& model) {
  const CsvTable t = CsvTable::Read(path, {"id", "stroke_m"});
  const int n = model.num_nodes();
  Eigen::VectorXd s(n);
  std::vector<bool> seen(n, false);
  const auto& c = model.config();
  for (size_t k = 0; k < t.rows.size(); ++k) {
    const auto it = model.geometry().index.find(t.rows[k][0]);
    if (it == model.geometry().index.end())
      throw std::runtime_error(fmt::format("{}: line {}: unknown actuator id '{}'", path, t.line[k], t.rows[k][0]));
    if (seen[it->second]) throw std::runtime_error(fmt::format("{}: line {}: actuator '{}' appears twice", path, t.line[k], t.rows[k][0]));
    seen[it->second] = true;
    const double v = t.Number(k, 1);
    if (v < c.stroke_min_m || v > c.stroke_max_m)
      throw std::runtime_error(fmt::format("{}: line {}: stroke {} m of actuator '{}' is outside the actuator range [{}, {}] m", path,
                                           t.line[k], v, t.rows[k][0], c.stroke_min_m, c.stroke_max_m));
    s[it->second] = v;
  }
  for (int i = 0; i < n; ++i)
    if (!seen[i]) throw std::runtime_error(fmt::format("{}: no stroke for actuator '{}'", path, model.geometry().ids[i]));
  return s;
}

std::string StrokesCsv(const Eigen::VectorXd& strokes, const ReflectorModel& model) {
  std::string out = "id,stroke_m\n";
  for (int i = 0; i < model.num_nodes(); ++i) out += model.geometry().ids[i] + "," + ExactDouble(strokes[i]) + "\n";
  return out;
}

}  // namespace fastcal::models
