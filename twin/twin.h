// A simulated as-built FAST (issue 7, docs/digital-twin.md): the nominal model plus
// seeded random construction deviations, solved by the real FE solver, and the laser
// total stations that measure its node targets.
//
// Deviations (models/fast/twin.toml, every value with its source or "assumed"):
//   main cables   unstressed length + U(-a, a) each          (fabrication)
//   down cables   unstressed length + U(-b, b) each          (fabrication, installation)
//   actuators     zero offset U(-c, c) each: a commanded stroke s puts the actuator top
//                 at upper + (s + offset) a (the encoder's zero is off)
//   cable steel   Young's modulus E_mean + U(-w, w) per cable (main, boundary, down)
//   measurement   every coordinate + N(0, sigma^2) per measurement; the measurement
//                 reference (control network) off by a rigid rotation about the sphere
//                 centre and an offset, N(0, sigma_ref^2) per axis, drawn once per twin:
//                 measured = Rot(rotation) x + offset + noise.
// The boundary cables, ring girder, loads and geometry are nominal.
//
// Determinism: the deviations and the reference error are pure functions of (nominal
// model, configuration, seed), bit for bit (std::mt19937_64, whose sequence the C++
// standard fixes, with our own uniform and normal transforms). Measurement noise comes
// from a separate stream of the same seed, so the same sequence of calls on a fresh
// Twin gives the same measurements bit for bit.
#pragma once

#include "fem/equilibrium.h"
#include "models/parameters.h"
#include "models/reflector_model.h"
#include "util/random.h"

#include <Eigen/Core>

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace fastcal::twin {

using fem::Vec3;

// The twin's deviation and measurement parameters (SI units).
struct TwinConfig {
  std::string path, text;
  double main_length_half_width_m = 0;              // uniform per main cable
  double down_length_half_width_m = 0;              // uniform per down cable
  double actuator_offset_half_width_m = 0;          // uniform per actuator
  double modulus_mean_pa = 0;                       // as-built cable steel modulus, mean
  double modulus_half_width_pa = 0;                 // uniform per cable about the mean
  double noise_sigma_m = 0;                         // measurement noise per coordinate
  double reference_offset_sigma_m = 0;              // measurement-frame offset per axis
  double reference_rotation_sigma_rad = 0;          // measurement-frame rotation per axis
  std::vector<models::ParameterRecord> parameters;  // as read, for reports
};

// Parses and checks a twin file; throws std::runtime_error naming the file and key.
TwinConfig LoadTwinConfig(const std::string& toml_path);
// The bundled twin file (models/fast/twin.toml).
std::string DefaultTwinPath();

// Deviations of a net from a nominal model: what the twin draws and the model update
// estimates (calib/model_update.h).
struct NetDeviations {
  Eigen::VectorXd main_length_m;      // [main cables] added to L0
  Eigen::VectorXd down_length_m;      // [actuators] added to the down cable's L0
  Eigen::VectorXd actuator_offset_m;  // [actuators] stroke zero offsets
  Eigen::VectorXd ea_scale;           // [all cables] EA = nominal EA * scale
  static NetDeviations Zero(const models::ReflectorModel& nominal);
};

// The model with the deviations' cable lengths and stiffnesses (not the actuator
// offsets: those act on the strokes). Throws std::invalid_argument on wrong sizes or a
// non-positive length or stiffness.
models::ReflectorModel ApplyDeviations(const models::ReflectorModel& nominal, const NetDeviations& d, const std::string& tag);

// Draws the deviations of a twin (stream 1 of the seed).
NetDeviations DrawDeviations(const models::ReflectorModel& nominal, const TwinConfig& config, std::uint64_t seed);

// The rigid error of the measurement reference: measured = Rot(rotation) x + offset.
struct ReferenceError {
  Vec3 offset_m = Vec3::Zero();
  Vec3 rotation_rad = Vec3::Zero();  // rotation vector (small), about the sphere centre
  Vec3 Apply(const Vec3& x) const;
};

// What the twin did with one command.
struct TwinResponse {
  fem::EquilibriumSummary summary;
  std::vector<Vec3> positions_m;   // true node positions (main-cable nodes)
  Eigen::VectorXd down_tension_n;  // true down-cable tensions
};

class Twin {
 public:
  // Draws the twin from the seed and solves its rest state at the base strokes S0 and
  // T0. `nominal` must outlive the twin. Throws std::runtime_error if the twin's
  // equilibrium cannot be found.
  Twin(const models::ReflectorModel& nominal, const TwinConfig& config, std::uint64_t seed,
       const fem::EquilibriumOptions& solver_options = {});
  // A twin with given deviations and reference error (tests).
  Twin(const models::ReflectorModel& nominal, const TwinConfig& config, NetDeviations truth, ReferenceError reference, std::uint64_t seed,
       const fem::EquilibriumOptions& solver_options = {});
  ~Twin();

  const models::ReflectorModel& nominal() const { return nominal_; }
  const models::ReflectorModel& as_built() const { return *as_built_; }
  const NetDeviations& truth() const { return truth_; }
  const ReferenceError& reference_error() const { return reference_; }
  const TwinConfig& config() const { return config_; }
  std::uint64_t seed() const { return seed_; }

  // Sends commanded strokes (one per actuator, m) at a uniform temperature: the
  // equilibrium of the as-built net, warm-started from the previous command. Throws
  // std::runtime_error if the solve fails (the twin keeps its previous state).
  TwinResponse Apply(const Eigen::VectorXd& strokes_m, double temperature_c);
  // One measurement of every node target: the reference error, then fresh noise.
  std::vector<Vec3> Measure(const std::vector<Vec3>& true_positions_m);
  // The average of `repeats` (>= 1) measurements.
  std::vector<Vec3> MeasureAveraged(const std::vector<Vec3>& true_positions_m, int repeats);
  int measurements() const { return measurements_; }
  int commands() const { return commands_; }

 private:
  void Init(const fem::EquilibriumOptions& solver_options);
  const models::ReflectorModel& nominal_;
  TwinConfig config_;
  std::uint64_t seed_ = 0;
  NetDeviations truth_;
  ReferenceError reference_;
  std::unique_ptr<models::ReflectorModel> as_built_;
  std::unique_ptr<fem::EquilibriumSolver> solver_;
  fem::State state_;
  fem::LoadCase last_;
  std::mt19937_64 noise_rng_;
  int measurements_ = 0, commands_ = 0;
};

// Portable seeded draws (util/random.h).
using util::SeededRandom;
using util::StreamEngine;

}  // namespace fastcal::twin
