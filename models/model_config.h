// The model file (TOML with units and sources): every parameter of the FAST model in SI
// units, parsed and range-checked. Knows nothing of the FE structure.
#pragma once

#include "geometry/paraboloid.h"
#include "models/parameters.h"

#include <string>
#include <vector>

namespace fastcal::models {

enum class RingModel { kFrame, kFixed };
enum class DownLength { kData, kTension };
using geometry::ParaboloidConvention;

// The site and frame ([site]) and the actuators' speed limits ([actuator]) for tracking
// (docs/tracking.md). The tracking library reads the same keys from a database's stored
// model text itself (tracking/site.h: it links no model code); this copy checks them
// when the model is loaded.
struct SiteConfig {
  double longitude_deg = 106.856667, latitude_deg = 25.652944, height_m = 1110.0288;  // WGS84, east and north positive
  double x_axis_azimuth_deg = 90;  // compass azimuth (north through east) of the model's +x axis
  bool right_handed = true;        // +y = +z cross +x with +z up
  double control_cycle_s = 0.5;
  double speed_tracking_max_m_s = 0.0008, speed_slewing_max_m_s = 0.0016;
};

// Every parameter of the model file, in SI units.
struct ModelConfig {
  std::string path;       // the model file
  std::string directory;  // its directory (table paths are relative to it)
  std::string text;       // the model file's text
  std::string name;
  std::string nodes_path, actuators_path, panels_path;
  double sphere_radius_m = 0;
  bool project_nodes_to_sphere = true;
  double reference_temperature_c = 20, min_temperature_c = -20, max_temperature_c = 50;
  double e_pa = 0, alpha_per_k = 0, density_kg_m3 = 0, gravity_m_s2 = 0;
  double main_area_m2 = 0, main_design_stress_pa = 0, main_min_stress_pa = 0, main_allowable_stress_pa = 0;
  double boundary_area_m2 = 0, boundary_design_stress_pa = 0, boundary_min_stress_pa = 0, boundary_allowable_stress_pa = 0;
  double down_area_m2 = 0, down_min_tension_n = 0, down_max_tension_n = 0, down_design_tension_n = 0;
  DownLength down_length = DownLength::kData;
  double stroke_min_m = 0, stroke_max_m = 0;
  RingModel ring = RingModel::kFrame;
  // ring_girder.model as the file says; a caller that sets `ring` to another value (the
  // CLI's --fixed-ear-plates) makes a model of another hash (ReflectorModel::hash()).
  RingModel ring_in_file = RingModel::kFrame;
  double ear_plate_radius_m = 0, ring_area_m2 = 0, ring_i_vertical_m4 = 0, ring_i_lateral_m4 = 0, ring_torsion_m4 = 0, ring_e_pa = 0,
         ring_g_pa = 0;
  int pillar_count = 50;
  double pillar_radial_n_per_m = 0, pillar_tangential_n_per_m = 0;
  double panel_areal_mass_kg_m2 = 0, node_disc_mass_kg = 0;
  bool cable_self_weight = true;
  ParaboloidConvention paraboloid = ParaboloidConvention::kFast;
  double focal_ratio = 0.4611, cumcm_focal_fraction = 0.466, aperture_diameter_m = 300;
  // The apex domain: the largest zenith angle of a paraboloid apex [deg] (FAST's
  // calibrated cap, paper section 2: zenith <= 40 deg). Not a key of the model file (so
  // the model's hash is unchanged); a library caller may set it on a parsed config.
  double max_zenith_deg = 40;
  SiteConfig site;
  // An updated model (issue 16, docs/measurements.md): the optional [update] table that
  // `fastcal update-model` writes. After form-finding the nominal base state, every
  // cable's EA is multiplied by update_ea_scale and every down cable's unstressed length
  // gets its correction from the table update_down_length_path (CSV
  // id,down_length_correction_m, one row per actuator); the other [update] keys are
  // provenance (hashed with the text, not read).
  bool has_update = false;
  double update_ea_scale = 1;
  std::string update_down_length_path;      // "" if the table is not given
  std::vector<ParameterRecord> parameters;  // as read, for reports
};

// Parses and checks the model file; throws std::runtime_error naming file and key.
ModelConfig LoadModelConfig(const std::string& toml_path);

// The model's temperature contract: true if `temperature_c` is finite and inside
// [min_temperature_c, max_temperature_c]; otherwise false and *why (if not null) reads
// "<temperature_c> degC is outside the model's range [min, max] degC (model file <path>)".
// Enforced by every library entry that takes a temperature (the calibration, the build,
// the twin); the CLI prefixes its flag's name.
bool CheckTemperature(const ModelConfig& config, double temperature_c, std::string* why = nullptr);

// The paraboloid parameters of the model ([sphere] radius, [paraboloid] table).
geometry::ParaboloidParams ParaboloidOf(const ModelConfig& config);

}  // namespace fastcal::models
