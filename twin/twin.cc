#include "twin/twin.h"

#include <Eigen/Geometry>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>
#include <toml++/toml.h>

namespace fastcal::twin {

TwinConfig LoadTwinConfig(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot open twin file", path));
  std::stringstream ss;
  ss << in.rdbuf();
  TwinConfig c;
  c.path = path;
  c.text = ss.str();
  toml::table root;
  try {
    root = toml::parse(c.text, path);
  } catch (const toml::parse_error& e) {
    throw std::runtime_error(fmt::format("{}: line {}: {}", path, e.source().begin.line, e.description()));
  }
  models::ParameterReader r(root, path);
  using D = models::Dimension;
  r.GetInt("twin.format_version", 1, 1);
  c.main_length_half_width_m = r.Get("main_cable.length_error_half_width", D::kLength, 0.0, 0.1);
  c.down_length_half_width_m = r.Get("down_cable.length_error_half_width", D::kLength, 0.0, 0.5);
  c.actuator_offset_half_width_m = r.Get("actuator.zero_offset_half_width", D::kLength, 0.0, 0.1);
  c.modulus_mean_pa = r.Get("steel.youngs_modulus_mean", D::kStress, 1e10, 1e12);
  c.modulus_half_width_pa = r.Get("steel.youngs_modulus_half_width", D::kStress, 0.0, 1e11);
  if (!(c.modulus_half_width_pa < 0.5 * c.modulus_mean_pa))
    throw std::runtime_error(fmt::format("{}: steel.youngs_modulus_half_width must be below half the mean", path));
  c.noise_sigma_m = r.Get("measurement.noise_sigma", D::kLength, 0.0, 0.1);
  c.reference_offset_sigma_m = r.Get("measurement.reference_offset_sigma", D::kLength, 0.0, 0.1);
  c.reference_rotation_sigma_rad = r.Get("measurement.reference_rotation_sigma", D::kAngle, 0.0, 0.1) * M_PI / 180;
  c.parameters = r.records();
  r.CheckNoUnknownKeys();
  return c;
}

std::string DefaultTwinPath() { return (std::filesystem::path(models::DefaultModelPath()).parent_path() / "twin.toml").string(); }

NetDeviations NetDeviations::Zero(const models::ReflectorModel& m) {
  NetDeviations d;
  d.main_length_m = Eigen::VectorXd::Zero(m.main_end() - m.main_begin());
  d.down_length_m = Eigen::VectorXd::Zero(m.num_nodes());
  d.actuator_offset_m = Eigen::VectorXd::Zero(m.num_nodes());
  d.ea_scale = Eigen::VectorXd::Ones(static_cast<Eigen::Index>(m.structure().cables.size()));
  return d;
}

models::ReflectorModel ApplyDeviations(const models::ReflectorModel& nominal, const NetDeviations& d, const std::string& tag) {
  const auto& cables = nominal.structure().cables;
  const int nm = nominal.main_end() - nominal.main_begin(), n = nominal.num_nodes();
  if (d.main_length_m.size() != nm || d.down_length_m.size() != n || d.actuator_offset_m.size() != n ||
      d.ea_scale.size() != static_cast<Eigen::Index>(cables.size()))
    throw std::invalid_argument("deviations: sizes do not match the model");
  std::vector<double> l0(cables.size()), ea(cables.size());
  for (size_t k = 0; k < cables.size(); ++k) {
    l0[k] = cables[k].unstressed_length_m;
    ea[k] = cables[k].ea_n * d.ea_scale[static_cast<Eigen::Index>(k)];
  }
  for (int k = 0; k < nm; ++k) l0[nominal.main_begin() + k] += d.main_length_m[k];
  for (int i = 0; i < n; ++i) l0[nominal.down_begin() + i] += d.down_length_m[i];
  return nominal.WithCableProperties(l0, ea, tag);
}

NetDeviations DrawDeviations(const models::ReflectorModel& m, const TwinConfig& c, std::uint64_t seed) {
  SeededRandom rng(seed, 1);
  NetDeviations d = NetDeviations::Zero(m);
  for (Eigen::Index k = 0; k < d.main_length_m.size(); ++k)
    d.main_length_m[k] = rng.Uniform(-c.main_length_half_width_m, c.main_length_half_width_m);
  for (Eigen::Index i = 0; i < d.down_length_m.size(); ++i)
    d.down_length_m[i] = rng.Uniform(-c.down_length_half_width_m, c.down_length_half_width_m);
  for (Eigen::Index i = 0; i < d.actuator_offset_m.size(); ++i)
    d.actuator_offset_m[i] = rng.Uniform(-c.actuator_offset_half_width_m, c.actuator_offset_half_width_m);
  const double e_nominal = m.config().e_pa;
  for (Eigen::Index k = 0; k < d.ea_scale.size(); ++k)
    d.ea_scale[k] = rng.Uniform(c.modulus_mean_pa - c.modulus_half_width_pa, c.modulus_mean_pa + c.modulus_half_width_pa) / e_nominal;
  return d;
}

Vec3 ReferenceError::Apply(const Vec3& x) const {
  const double angle = rotation_rad.norm();
  const Vec3 rotated = angle > 0 ? Eigen::AngleAxisd(angle, rotation_rad / angle) * x : x;
  return rotated + offset_m;
}

namespace {

ReferenceError DrawReference(const TwinConfig& c, std::uint64_t seed) {
  SeededRandom rng(seed, 2);
  ReferenceError r;
  for (int k = 0; k < 3; ++k) r.offset_m[k] = c.reference_offset_sigma_m * rng.Normal();
  for (int k = 0; k < 3; ++k) r.rotation_rad[k] = c.reference_rotation_sigma_rad * rng.Normal();
  return r;
}

}  // namespace

Twin::Twin(const models::ReflectorModel& nominal, const TwinConfig& config, std::uint64_t seed,
           const fem::EquilibriumOptions& solver_options)
    : nominal_(nominal), config_(config), seed_(seed) {
  truth_ = DrawDeviations(nominal, config, seed);
  reference_ = DrawReference(config, seed);
  Init(solver_options);
}

Twin::Twin(const models::ReflectorModel& nominal, const TwinConfig& config, NetDeviations truth, ReferenceError reference,
           std::uint64_t seed, const fem::EquilibriumOptions& solver_options)
    : nominal_(nominal), config_(config), seed_(seed), truth_(std::move(truth)), reference_(reference) {
  Init(solver_options);
}

Twin::~Twin() = default;

void Twin::Init(const fem::EquilibriumOptions& solver_options) {
  as_built_ = std::make_unique<models::ReflectorModel>(ApplyDeviations(nominal_, truth_, fmt::format("twin seed {}", seed_)));
  solver_ = std::make_unique<fem::EquilibriumSolver>(as_built_->structure(), solver_options);
  noise_rng_ = StreamEngine(seed_, 3);
  state_.u = Eigen::VectorXd::Zero(as_built_->structure().num_free_dofs());
  last_ = as_built_->BaseLoadCase();
  // The rest state: the base strokes (with the actuators' zero offsets) at T0.
  Apply(nominal_.base_strokes(), nominal_.config().reference_temperature_c);
  commands_ = 0;
}

TwinResponse Twin::Apply(const Eigen::VectorXd& strokes_m, double temperature_c) {
  if (strokes_m.size() != nominal_.num_nodes())
    throw std::invalid_argument(fmt::format("twin: {} strokes for {} actuators", strokes_m.size(), nominal_.num_nodes()));
  if (!strokes_m.allFinite() || !std::isfinite(temperature_c)) throw std::invalid_argument("twin: non-finite strokes or temperature");
  if (std::string why; !models::CheckTemperature(nominal_.config(), temperature_c, &why))
    throw std::invalid_argument("twin: temperature " + why);
  const fem::LoadCase target = as_built_->MakeLoadCase(strokes_m + truth_.actuator_offset_m, temperature_c);
  fem::State st = state_;
  TwinResponse r;
  r.summary = solver_->Solve(last_, target, &st);
  if (!r.summary.converged) {
    // Once more from the rest state (a far command).
    st.u = Eigen::VectorXd::Zero(as_built_->structure().num_free_dofs());
    r.summary = solver_->Solve(as_built_->BaseLoadCase(), target, &st);
  }
  if (!r.summary.converged) throw std::runtime_error("twin: the as-built equilibrium did not converge: " + r.summary.BriefReport());
  state_ = st;
  last_ = target;
  ++commands_;
  const fem::Structure& s = as_built_->structure();
  const int n = nominal_.num_nodes();
  r.positions_m.resize(n);
  for (int i = 0; i < n; ++i) r.positions_m[i] = state_.Position(s, i);
  const auto cr = fem::CableResponses(s, target, state_);
  r.down_tension_n.resize(n);
  for (int i = 0; i < n; ++i) r.down_tension_n[i] = cr[as_built_->down_begin() + i].tension_n;
  return r;
}

std::vector<Vec3> Twin::Measure(const std::vector<Vec3>& x) {
  SeededRandom rng(&noise_rng_);
  std::vector<Vec3> y(x.size());
  for (size_t i = 0; i < x.size(); ++i) {
    y[i] = reference_.Apply(x[i]);
    for (int k = 0; k < 3; ++k) y[i][k] += config_.noise_sigma_m * rng.Normal();
  }
  ++measurements_;
  return y;
}

std::vector<Vec3> Twin::MeasureAveraged(const std::vector<Vec3>& x, int repeats) {
  if (repeats < 1) throw std::invalid_argument("twin: repeats must be >= 1");
  std::vector<Vec3> sum(x.size(), Vec3::Zero());
  for (int r = 0; r < repeats; ++r) {
    const std::vector<Vec3> y = Measure(x);
    for (size_t i = 0; i < x.size(); ++i) sum[i] += y[i];
  }
  for (auto& v : sum) v /= repeats;
  return sum;
}

}  // namespace fastcal::twin
