// The FAST reflector model: the model file (TOML) and its geometry tables, the FE
// structure built from them, and the form-found base state.
//
// Structure layout (indices are stable and documented for every consumer):
//   nodes 0 .. N-1           the main-cable nodes, in the row order of nodes.csv
//   nodes N .. N+B-1         the ear plates of the ring girder (one per boundary node,
//                            in increasing azimuth), frame nodes with 6 DOFs
//   cables [main_begin, main_end)         main cables (unique panel edges)
//   cables [boundary_begin, boundary_end) boundary cable of ear plate k
//   cables [down_begin, down_end)         down-tied cable of node i = down_begin + i
//   anchors 0 .. N-1         actuator tops: upper_i + s_i a_i, with a_i the unit actuator
//                            axis from the ground anchor to the top (toward the centre)
// Strokes s are positive toward the sphere centre (CUMCM convention), in metres.
#pragma once

#include "fem/equilibrium.h"
#include "fem/form_finding.h"
#include "fem/structure.h"
#include "models/geometry.h"
#include "models/model_config.h"
#include "models/parameters.h"

#include <Eigen/Core>

#include <array>
#include <string>
#include <unordered_map>
#include <vector>

namespace fastcal::models {

struct LoadOptions {
  // Form-find the base state (S0, the base tensions, the cables' unstressed lengths and
  // the ring girder's self-stress; ~10 s for FAST). false: only the model file, its
  // tables and the structure's topology -- enough for counts, parsing, the geometry and
  // stroke tables -- and has_base_state() is false (see the accessors).
  bool form_find = true;
  fem::FormFindingOptions form_finding;
  // False (and why, naming the field) if form_find and form_finding.Check fails.
  bool Check(std::string* why) const;
};

class ReflectorModel {
 public:
  // Loads the model file and its tables, builds the structure and form-finds the base
  // state. Throws std::runtime_error with a clear message on bad input or a failed
  // form-finding, std::invalid_argument for bad options.
  static ReflectorModel Load(const std::string& model_toml, const fem::FormFindingOptions& ff = {});
  // The same, or without the base state (options.form_find = false: no form-finding).
  static ReflectorModel Load(const std::string& model_toml, const LoadOptions& options);
  // The same from an already parsed (and possibly edited) configuration.
  static ReflectorModel FromConfig(ModelConfig config, const fem::FormFindingOptions& ff = {});
  static ReflectorModel FromConfig(ModelConfig config, const LoadOptions& options);

  // True if the base state was form-found (LoadOptions::form_find). Without it
  // base_strokes(), base_tensions(), form_finding_summary() and BaseLoadCase() throw
  // std::logic_error, and structure() has the cables' chord lengths as unstressed
  // lengths and no ring self-stress (its topology, counts and loads are final).
  bool has_base_state() const { return has_base_state_; }

  const ModelConfig& config() const { return config_; }
  const Geometry& geometry() const { return geometry_; }
  const fem::Structure& structure() const { return structure_; }
  // A mutable copy of the structure, e.g. for the CalculiX export with other supports.
  int num_nodes() const { return static_cast<int>(geometry_.ids.size()); }
  int num_ear_plates() const { return static_cast<int>(geometry_.boundary_nodes.size()); }
  int main_begin() const { return 0; }
  int main_end() const { return static_cast<int>(geometry_.main_cables.size()); }
  int boundary_begin() const { return main_end(); }
  int boundary_end() const { return boundary_begin() + num_ear_plates(); }
  int down_begin() const { return boundary_end(); }
  int down_end() const { return down_begin() + num_nodes(); }
  // Unit actuator axis of node i (from the ground anchor to the top).
  const Vec3& actuator_axis(int i) const { return axis_[i]; }
  const std::vector<Vec3>& actuator_axes() const { return axis_; }

  // Actuator top positions for the given strokes (size num_nodes) [m].
  std::vector<Vec3> Anchors(const Eigen::VectorXd& strokes_m) const;
  fem::LoadCase MakeLoadCase(const Eigen::VectorXd& strokes_m, double temperature_c) const;
  // The base state: strokes S0 at T0, in which every node is on the base sphere.
  const Eigen::VectorXd& base_strokes() const {
    RequireBaseState("base_strokes");
    return s0_;
  }
  fem::LoadCase BaseLoadCase() const { return MakeLoadCase(base_strokes(), config_.reference_temperature_c); }
  // Form-found tensions at the base state, one per cable [N].
  const std::vector<double>& base_tensions() const {
    RequireBaseState("base_tensions");
    return base_tensions_;
  }
  const fem::FormFindingSummary& form_finding_summary() const {
    RequireBaseState("form_finding_summary");
    return ff_summary_;
  }
  // sha256 of the model file's text and the three tables (hex), and of the ring model
  // when config().ring differs from the file's (ring_in_file); for a model from
  // WithCableProperties, of the parent's hash, the tag and the new properties.
  const std::string& hash() const { return hash_; }

  // A copy with every cable's unstressed length L0 (at T0) [m] and axial stiffness EA
  // [N] replaced (one value per cable, in cable order; all finite and > 0, else
  // std::invalid_argument): an as-built or an updated model (calib/twin.h). Everything
  // else is kept -- the base strokes S0, the ring girder's self-stress, the loads -- so
  // the base load case is an exact equilibrium at u = 0 only for the form-found
  // properties (solvers start from u = 0 and find the new equilibrium). `tag` (e.g.
  // "twin seed 7") names the change in the hash.
  ReflectorModel WithCableProperties(const std::vector<double>& unstressed_length_m, const std::vector<double>& ea_n,
                                     const std::string& tag) const;
  // Total lumped gravity load [N] and its parts.
  double total_weight_n() const { return total_weight_n_; }
  double panel_weight_n() const { return panel_weight_n_; }

 private:
  void Build();
  void FormFind(const fem::FormFindingOptions& ff);
  // Throws std::logic_error naming `what` and the model file unless has_base_state().
  void RequireBaseState(const char* what) const {
    if (!has_base_state_) ThrowNoBaseState(what);
  }
  [[noreturn]] void ThrowNoBaseState(const char* what) const;
  void ApplyUpdate();  // the config's [update] (after form-finding)
  bool has_base_state_ = false;
  ModelConfig config_;
  Geometry geometry_;
  fem::Structure structure_;
  std::vector<Vec3> axis_;
  Eigen::VectorXd s0_;
  std::vector<double> base_tensions_;
  fem::FormFindingSummary ff_summary_;
  std::string hash_;
  double total_weight_n_ = 0, panel_weight_n_ = 0;
};

// The bundled default model file, looked up in this order (docs/install.md):
//   1. $FASTCAL_MODEL (a model file), if set and not empty;
//   2. $FASTCAL_MODEL_DIR/model.toml, if FASTCAL_MODEL_DIR is set and not empty;
//   3. util::DataDir()/models/fast/model.toml: relative to the running program,
//      <prefix>/bin/fastcal -> <prefix>/share/fastcal/models/fast (the build tree stages
//      the same layout in <build>/share/fastcal).
// Never a path compiled in from the source tree. The file may not exist: the loader's
// error then carries DefaultModelLookup().
std::string DefaultModelPath();

// One sentence saying where the default model was looked for and how to give one, for
// the error when DefaultModelPath() cannot be opened.
std::string DefaultModelLookup();

// Reads a stroke table (CSV `id,stroke_m`, one row per actuator, any order) for the
// model; throws naming file, line and value on unknown/duplicate/missing ids,
// non-finite strokes or strokes outside the actuator range.
Eigen::VectorXd ReadStrokes(const std::string& path, const ReflectorModel& model);
// CSV text of a stroke table (17 significant digits: reads back bit for bit).
std::string StrokesCsv(const Eigen::VectorXd& strokes_m, const ReflectorModel& model);

}  // namespace fastcal::models
