#include "models/model_config.h"

#include "models/reflector_model.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

namespace fastcal::models {

namespace fs = std::filesystem;

ModelConfig LoadModelConfig(const std::string& path) {
  if (std::error_code ec; fs::is_directory(path, ec)) {
    // (An ifstream opens a directory and reads nothing: every key would be "missing".)
    const fs::path inside = fs::path(path) / "model.toml";
    throw std::runtime_error(fmt::format("{}: is a directory, not a model file{}", path,
                                         fs::exists(inside, ec) ? fmt::format(" (did you mean {}?)", inside.string()) : ""));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    if (path == DefaultModelPath()) throw std::runtime_error(fmt::format("{}: cannot open model file ({})", path, DefaultModelLookup()));
    throw std::runtime_error(fmt::format("{}: cannot open model file", path));
  }
  std::stringstream ss;
  ss << in.rdbuf();
  ModelConfig c;
  c.path = path;
  c.text = ss.str();
  c.directory = fs::absolute(fs::path(path)).parent_path().string();
  toml::table root;
  try {
    root = toml::parse(c.text, path);
  } catch (const toml::parse_error& e) {
    throw std::runtime_error(fmt::format("{}: line {}: {}", path, e.source().begin.line, e.description()));
  }
  ParameterReader r(root, path);
  using D = Dimension;
  const long version = r.GetInt("model.format_version", 1, 1);
  (void)version;
  c.name = r.GetString("model.name", {});
  auto rel = [&c](const std::string& p) { return (fs::path(c.directory) / p).lexically_normal().string(); };
  c.nodes_path = rel(r.GetPath("geometry.nodes"));
  c.actuators_path = rel(r.GetPath("geometry.actuators"));
  c.panels_path = rel(r.GetPath("geometry.panels"));
  c.sphere_radius_m = r.Get("geometry.sphere_radius", D::kLength, 1.0, 1e4);
  c.project_nodes_to_sphere = r.GetBool("geometry.project_nodes_to_sphere");
  c.reference_temperature_c = r.Get("temperature.reference", D::kTemperature, -60, 80);
  c.min_temperature_c = r.Get("temperature.min", D::kTemperature, -80, 80);
  c.max_temperature_c = r.Get("temperature.max", D::kTemperature, -80, 100);
  if (!(c.min_temperature_c <= c.reference_temperature_c && c.reference_temperature_c <= c.max_temperature_c))
    throw std::runtime_error(fmt::format("{}: temperature: need min <= reference <= max (have {}, {}, {})", path, c.min_temperature_c,
                                         c.reference_temperature_c, c.max_temperature_c));
  c.e_pa = r.Get("steel.youngs_modulus", D::kStress, 1e9, 1e12);
  c.alpha_per_k = r.Get("steel.thermal_expansion", D::kPerKelvin, 0.0, 1e-4);
  c.density_kg_m3 = r.Get("steel.density", D::kDensity, 0.0, 3e4);
  c.gravity_m_s2 = r.Get("steel.gravity", D::kAcceleration, 0.0, 20.0);
  c.main_area_m2 = r.Get("main_cable.area", D::kArea, 1e-6, 1e-1);
  c.main_design_stress_pa = r.Get("main_cable.design_stress", D::kStress, 1e6, 3e9);
  c.main_min_stress_pa = r.Get("main_cable.form_finding_min_stress", D::kStress, 0.0, 3e9);
  c.main_allowable_stress_pa = r.Get("main_cable.allowable_stress", D::kStress, 1e6, 3e9);
  c.boundary_area_m2 = r.Get("boundary_cable.area", D::kArea, 1e-6, 1e-1);
  c.boundary_design_stress_pa = r.Get("boundary_cable.design_stress", D::kStress, 1e6, 3e9);
  c.boundary_min_stress_pa = r.Get("boundary_cable.form_finding_min_stress", D::kStress, 0.0, 3e9);
  c.boundary_allowable_stress_pa = r.Get("boundary_cable.allowable_stress", D::kStress, 1e6, 3e9);
  for (const auto& [name, lo, design, hi] :
       {std::tuple{"main_cable", c.main_min_stress_pa, c.main_design_stress_pa, c.main_allowable_stress_pa},
        std::tuple{"boundary_cable", c.boundary_min_stress_pa, c.boundary_design_stress_pa, c.boundary_allowable_stress_pa}})
    if (!(lo < design && design < hi))
      throw std::runtime_error(
          fmt::format("{}: {}: need form_finding_min_stress < design_stress < allowable_stress "
                      "(have {:g}, {:g}, {:g} Pa)",
                      path, name, lo, design, hi));
  c.down_area_m2 = r.Get("down_cable.area", D::kArea, 1e-6, 1e-1);
  c.down_min_tension_n = r.Get("down_cable.min_tension", D::kForce, 0.0, 1e7);
  c.down_max_tension_n = r.Get("down_cable.max_tension", D::kForce, 1.0, 1e7);
  c.down_design_tension_n = r.Get("down_cable.design_tension", D::kForce, 1.0, 1e7);
  if (!(c.down_min_tension_n < c.down_design_tension_n && c.down_design_tension_n < c.down_max_tension_n))
    throw std::runtime_error(fmt::format("{}: down_cable: need min_tension < design_tension < max_tension", path));
  c.down_length = r.GetString("down_cable.unstressed_length", {"data", "tension"}) == "data" ? DownLength::kData : DownLength::kTension;
  c.stroke_min_m = r.Get("actuator.stroke_min", D::kLength, -10.0, 0.0);
  c.stroke_max_m = r.Get("actuator.stroke_max", D::kLength, 0.0, 10.0);
  c.site.speed_tracking_max_m_s = r.Get("actuator.speed_tracking_max", D::kSpeed, 1e-6, 1.0);
  c.site.speed_slewing_max_m_s = r.Get("actuator.speed_slewing_max", D::kSpeed, 1e-6, 1.0);
  c.ring = r.GetString("ring_girder.model", {"frame", "fixed"}) == "frame" ? RingModel::kFrame : RingModel::kFixed;
  c.ring_in_file = c.ring;
  c.ear_plate_radius_m = r.Get("ring_girder.ear_plate_radius", D::kLength, 1.0, 1e4);
  if (!(c.ear_plate_radius_m < c.sphere_radius_m))
    throw std::runtime_error(fmt::format("{}: ring_girder.ear_plate_radius must be below geometry.sphere_radius", path));
  c.ring_area_m2 = r.Get("ring_girder.area", D::kArea, 1e-6, 1e3);
  c.ring_i_vertical_m4 = r.Get("ring_girder.i_vertical", D::kSecondMoment, 1e-9, 1e4);
  c.ring_i_lateral_m4 = r.Get("ring_girder.i_lateral", D::kSecondMoment, 1e-9, 1e4);
  c.ring_torsion_m4 = r.Get("ring_girder.torsion", D::kSecondMoment, 1e-9, 1e4);
  c.ring_e_pa = r.Get("ring_girder.youngs_modulus", D::kStress, 1e9, 1e12);
  c.ring_g_pa = r.Get("ring_girder.shear_modulus", D::kStress, 1e9, 1e12);
  c.pillar_count = static_cast<int>(r.GetInt("pillars.count", 3, 1000));
  c.pillar_radial_n_per_m = r.Get("pillars.radial_stiffness", D::kStiffness, 1.0, 1e13);
  c.pillar_tangential_n_per_m = r.Get("pillars.tangential_stiffness", D::kStiffness, 1.0, 1e13);
  c.panel_areal_mass_kg_m2 = r.Get("loads.panel_areal_mass", D::kMassPerArea, 0.0, 1e3);
  c.node_disc_mass_kg = r.Get("loads.node_disc_mass", D::kMass, 0.0, 1e5);
  c.cable_self_weight = r.GetBool("loads.cable_self_weight");
  c.paraboloid = geometry::ParseParaboloidConvention(r.GetString("paraboloid.convention", {"fast", "cumcm"}));
  c.focal_ratio = r.Get("paraboloid.focal_ratio", D::kDimensionless, 0.1, 2.0);
  c.cumcm_focal_fraction = r.Get("paraboloid.cumcm_focal_fraction", D::kDimensionless, 0.1, 0.9);
  c.aperture_diameter_m = r.Get("paraboloid.aperture_diameter", D::kLength, 1.0, 2 * c.sphere_radius_m);
  c.site.longitude_deg = r.Get("site.longitude", D::kAngle, -180.0, 180.0);
  c.site.latitude_deg = r.Get("site.latitude", D::kAngle, -90.0, 90.0);
  c.site.height_m = r.Get("site.height", D::kLength, -1000.0, 10000.0);
  c.site.x_axis_azimuth_deg = r.Get("site.x_axis_azimuth", D::kAngle, -360.0, 360.0);
  c.site.right_handed = r.GetString("site.handedness", {"right", "left"}) == "right";
  c.site.control_cycle_s = r.Get("site.control_cycle", D::kTime, 0.01, 60.0);
  c.parameters = r.records();
  if (const toml::table* u = root["update"].as_table()) {
    c.has_update = true;
    // Read: ea_scale, down_length_corrections; the others are the provenance that
    // `fastcal update-model` writes (app/twin_commands.cc), hashed with the text.
    for (const char* k :
         {"ea_scale", "down_length_corrections", "parent_sha256", "parent_name", "software", "ea_scale_sigma", "down_length_uncertainty",
          "non_identifiable", "frame_offset_m", "ceres_summary", "summary", "robust_loss", "outliers", "outlier_list", "covariance"})
      r.Accept(std::string("update.") + k);
    r.AcceptTree("update.surveys");
    if (const auto* v = u->get("ea_scale")) {
      const std::optional<double> x = v->value<double>();
      if (!x || !(*x > 0.5 && *x < 2)) throw std::runtime_error(fmt::format("{}: update.ea_scale must be a number in (0.5, 2)", path));
      c.update_ea_scale = *x;
    }
    if (const auto* v = u->get("down_length_corrections")) {
      const std::optional<std::string> x = v->value<std::string>();
      if (!x || x->empty()) throw std::runtime_error(fmt::format("{}: update.down_length_corrections must be a file name", path));
      c.update_down_length_path = rel(*x);
    }
  }
  r.CheckNoUnknownKeys();
  return c;
}

bool CheckTemperature(const ModelConfig& c, double t, std::string* why) {
  if (std::isfinite(t) && t >= c.min_temperature_c && t <= c.max_temperature_c) return true;
  if (why)
    *why = fmt::format("{} degC is outside the model's range [{}, {}] degC (model file {})", t, c.min_temperature_c, c.max_temperature_c,
                       c.path.empty() ? "in memory" : c.path);
  return false;
}

geometry::ParaboloidParams ParaboloidOf(const ModelConfig& c) {
  geometry::ParaboloidParams p;
  p.convention = c.paraboloid;
  p.sphere_radius_m = c.sphere_radius_m;
  p.focal_ratio = c.focal_ratio;
  p.cumcm_focal_fraction = c.cumcm_focal_fraction;
  p.aperture_diameter_m = c.aperture_diameter_m;
  return p;
}

}  // namespace fastcal::models
