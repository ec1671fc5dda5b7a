// The as-built twin, site calibration and model updating (issue 7) on the bundled
// FAST model: seeded reproducibility, the calibration loop's termination, the
// analytic Jacobian against ceres::GradientChecker, and recovery of a small twin's
// truth by the model update.
#include "twin/twin.h"
#include "twin/model_update.h"
#include "twin/site_calibration.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

namespace fastcal::calib {
namespace {

const models::ReflectorModel& Model() {
  static const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  return m;
}

twin::TwinConfig Config() { return twin::LoadTwinConfig(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/twin.toml"); }

// A quiet twin: no deviations, no measurement errors.
twin::TwinConfig QuietConfig() {
  twin::TwinConfig c = Config();
  c.main_length_half_width_m = c.down_length_half_width_m = c.actuator_offset_half_width_m = 0;
  c.modulus_half_width_pa = 0;
  c.noise_sigma_m = c.reference_offset_sigma_m = c.reference_rotation_sigma_rad = 0;
  return c;
}

TEST(Twin, TheBundledFileHasEveryValueWithItsSource) {
  const twin::TwinConfig c = Config();
  EXPECT_EQ(c.parameters.size(), 8u);
  for (const auto& p : c.parameters) EXPECT_TRUE(p.source == "published" || p.source == "assumed") << p.key;
  EXPECT_DOUBLE_EQ(c.down_length_half_width_m, 0.020);
  EXPECT_DOUBLE_EQ(c.modulus_mean_pa, 190e9);
}

TEST(Twin, ABadFileIsAClearError) {
  const std::string path = ::testing::TempDir() + "/bad_twin.toml";
  {
    std::ofstream f(path);
    f << Config().text;
    f << "\n";
  }
  std::string text = Config().text;
  const auto pos = text.find("value = 20.0, unit = \"mm\"");
  ASSERT_NE(pos, std::string::npos);
  text.replace(pos, 25, "value = 20.0, unit = \"kg\"");
  { std::ofstream(path) << text; }
  try {
    twin::LoadTwinConfig(path);
    FAIL() << "accepted a length in kg";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("down_cable.length_error_half_width"), std::string::npos) << e.what();
  }
  EXPECT_THROW(twin::LoadTwinConfig(::testing::TempDir() + "/missing_twin.toml"), std::runtime_error);
}

TEST(Twin, TheSameSeedGivesTheSameTwinAndMeasurementsBitForBit) {
  const models::ReflectorModel& m = Model();
  const twin::TwinConfig c = Config();
  twin::Twin a(m, c, 7), b(m, c, 7), other(m, c, 8);
  EXPECT_TRUE(a.truth().down_length_m == b.truth().down_length_m);
  EXPECT_TRUE(a.truth().main_length_m == b.truth().main_length_m);
  EXPECT_TRUE(a.truth().ea_scale == b.truth().ea_scale);
  EXPECT_TRUE(a.truth().actuator_offset_m == b.truth().actuator_offset_m);
  EXPECT_TRUE(a.reference_error().offset_m == b.reference_error().offset_m);
  EXPECT_FALSE(a.truth().down_length_m == other.truth().down_length_m);
  EXPECT_EQ(a.as_built().hash(), b.as_built().hash());
  EXPECT_NE(a.as_built().hash(), m.hash());
  // The deviations lie in their ranges and fill them.
  EXPECT_LE(a.truth().down_length_m.cwiseAbs().maxCoeff(), c.down_length_half_width_m);
  EXPECT_GE(a.truth().down_length_m.cwiseAbs().maxCoeff(), 0.95 * c.down_length_half_width_m);
  EXPECT_LE(a.truth().main_length_m.cwiseAbs().maxCoeff(), c.main_length_half_width_m);
  const double e_mean = a.truth().ea_scale.mean() * m.config().e_pa;
  EXPECT_NEAR(e_mean, c.modulus_mean_pa, 0.5e9);
  // The same commands and measurements: the same numbers.
  const Eigen::VectorXd s = m.base_strokes();
  const twin::TwinResponse ra = a.Apply(s, 6.0), rb = b.Apply(s, 6.0);
  const auto ya = a.MeasureAveraged(ra.positions_m, 3), yb = b.MeasureAveraged(rb.positions_m, 3);
  double worst_rest = 0;
  for (int i = 0; i < m.num_nodes(); ++i) {
    ASSERT_TRUE(ra.positions_m[i] == rb.positions_m[i]) << i;
    ASSERT_TRUE(ya[i] == yb[i]) << i;
    worst_rest = std::max(worst_rest, std::abs(ra.positions_m[i].norm() - m.config().sphere_radius_m));
  }
  // +-20 mm down cables put the nodes up to a few cm off the sphere.
  std::printf("twin seed 7 at S0, 6 degC: largest radial error %.1f mm\n", worst_rest * 1e3);
  EXPECT_GT(worst_rest, 0.010);
  EXPECT_LT(worst_rest, 0.100);
}

TEST(Twin, MeasurementNoiseAndReferenceErrorHaveTheirConfiguredSize) {
  const models::ReflectorModel& m = Model();
  twin::TwinConfig c = QuietConfig();
  c.noise_sigma_m = 1e-3;
  twin::ReferenceError ref;
  ref.offset_m = Vec3(0, 0, 2e-3);
  twin::Twin twin(m, c, twin::NetDeviations::Zero(m), ref, 3);
  const auto x = m.geometry().nodes_m;
  const auto y = twin.Measure(x);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  double ss = 0;
  for (size_t i = 0; i < x.size(); ++i) mean += (y[i] - x[i]) / x.size();
  for (size_t i = 0; i < x.size(); ++i) ss += (y[i] - x[i] - mean).squaredNorm();
  const double sigma = std::sqrt(ss / (3.0 * x.size()));
  EXPECT_NEAR(sigma, 1e-3, 0.05e-3);
  EXPECT_NEAR(mean.z(), 2e-3, 0.1e-3);
  const auto y3 = twin.MeasureAveraged(x, 4);
  ss = 0;
  for (size_t i = 0; i < x.size(); ++i) ss += (y3[i] - x[i] - ref.offset_m).squaredNorm();
  EXPECT_NEAR(std::sqrt(ss / (3.0 * x.size())), 0.5e-3, 0.03e-3);
}

TEST(TwinSiteCalibration, BaseSphereLoopTerminatesAndReachesEpsilon) {
  const models::ReflectorModel& m = Model();
  twin::Twin twin(m, Config(), 11);
  const std::vector<bool> all(m.num_nodes(), true);
  twin::SiteCalibrationOptions o;
  o.tolerance_m = 2e-3;
  o.repeats = 3;
  const twin::SiteCalibrationResult r = twin::SiteCalibrate(&twin, nullptr, 20.0, m.base_strokes(), all, all, o);
  std::printf("%s\n  measured RMS per epoch (mm):", r.BriefReport().c_str());
  for (double v : r.measured_rms_m) std::printf(" %.3f", v * 1e3);
  std::printf("\n  true RMS per epoch (mm):");
  for (double v : r.true_rms_m) std::printf(" %.3f", v * 1e3);
  std::printf("\n");
  ASSERT_TRUE(r.converged) << r.BriefReport();
  EXPECT_LT(r.measured_rms_m.back(), 2e-3);
  EXPECT_GT(r.measured_rms_m.front(), 5e-3);  // the as-built net starts far off
  EXPECT_LE(r.iterations, 6);
  EXPECT_LT(r.true_rms_m.back(), 2.5e-3);
  EXPECT_EQ(r.measurements, 3 * (r.iterations + 1));
}

TEST(TwinSiteCalibration, AnUnreachableEpsilonFailsAfterTheIterationLimit) {
  const models::ReflectorModel& m = Model();
  twin::Twin twin(m, Config(), 11);
  const std::vector<bool> all(m.num_nodes(), true);
  twin::SiteCalibrationOptions o;
  o.tolerance_m = 0.2e-3;  // below the 1 mm measurement noise
  o.max_iterations = 3;
  const twin::SiteCalibrationResult r = twin::SiteCalibrate(&twin, nullptr, 20.0, m.base_strokes(), all, all, o);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.iterations, 3);
  EXPECT_EQ(r.measured_rms_m.size(), 4u);
  EXPECT_NE(r.message.find("after 3 corrections"), std::string::npos) << r.message;
  o.gain = 0;
  std::string why;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_THROW(twin::SiteCalibrate(&twin, nullptr, 20.0, m.base_strokes(), all, all, o), std::invalid_argument);
}

TEST(TwinModelUpdate, StateShapeCostPassesGradientChecker) {
  const models::ReflectorModel& m = Model();
  // A state away from the base: strokes S0 + a smooth pattern, at 6 degC.
  twin::ObservedState base;
  base.label = "test";
  base.temperature_c = 6.0;
  base.strokes_m = m.base_strokes();
  for (int i = 0; i < m.num_nodes(); ++i) base.strokes_m[i] += 0.05 * std::sin(m.geometry().nodes_m[i].x() / 60.0);
  base.measured_m = m.geometry().nodes_m;
  base.sigma_m = 1e-3;
  // The checker differentiates by Ridders' method, whose first step is
  // max(ridders_relative_initial_step_size, that times |x|): 1e-2 by default, a 1 cm
  // cable-length change, outside the linear range of a net with nearly slack down
  // cables; 1e-4 m keeps it linear and Ridders' extrapolation does the rest.
  ceres::NumericDiffOptions nd;
  nd.ridders_relative_initial_step_size = 1e-4;
  double worst = 0;
  const double c_values[] = {0.004, -0.003, 0.01, 0.0, -0.008};
  int k = 0;
  for (const int j : {0, 17, 500, 1111, 2000}) {
    // One down cable per check, with the targets within 20 m of its node: farther away
    // its length moves a node by less than 1e-5 of its own motion, and entry by entry
    // finite differences of the equilibrium meet the round-off of the positions
    // (~3e-14 m at 300 m).
    twin::ObservedState st = base;
    for (int i = 0; i < m.num_nodes(); ++i)
      if ((m.geometry().nodes_m[i] - m.geometry().nodes_m[j]).norm() < 20.0) st.nodes.push_back(i);
    ASSERT_GE(st.nodes.size(), 5u);
    twin::StateShapeCost cost(m, st, {j}, true, true);
    double c = c_values[k++], theta = 0.97;
    double t[3] = {1e-3, -2e-3, 5e-4};
    std::vector<const double*> params = {&c, &theta, t};
    ceres::GradientChecker checker(&cost, static_cast<const std::vector<const ceres::Manifold*>*>(nullptr), nd);
    ceres::GradientChecker::ProbeResults results;
    EXPECT_TRUE(checker.Probe(params.data(), 1e-5, &results)) << "down cable " << j << ": " << results.error_log;
    worst = std::max(worst, results.maximum_relative_error);
  }
  std::printf("GradientChecker: max relative error %.3g\n", worst);
}

// A small twin: a handful of down-cable errors, a modulus 3 % low, a reference offset,
// 0.2 mm noise; the update estimates 30 corrections (the deviated ones among them),
// theta and the offset from the base sphere and two other states.
TEST(TwinModelUpdate, ASmallTwinIsRecoveredWithinItsNoise) {
  const models::ReflectorModel& m = Model();
  twin::TwinConfig c = QuietConfig();
  c.noise_sigma_m = 0.2e-3;
  twin::NetDeviations truth = twin::NetDeviations::Zero(m);
  std::vector<int> down;
  for (int j = 0; j < 30; ++j) down.push_back((j * 577 + 13) % m.num_nodes());
  const double dev[] = {0.015, -0.012, 0.008, -0.018, 0.010};
  for (int j = 0; j < 5; ++j) truth.down_length_m[down[3 * j]] = dev[j];
  truth.ea_scale.setConstant(0.97);
  twin::ReferenceError ref;
  ref.offset_m = Vec3(0.4e-3, -0.3e-3, 0.8e-3);
  twin::Twin twin(m, c, truth, ref, 6);
  std::vector<twin::ObservedState> states;
  const double amplitude[] = {0.0, 0.15, -0.12};
  for (int k = 0; k < 3; ++k) {
    twin::ObservedState st;
    st.label = fmt::format("state {}", k);
    st.temperature_c = k == 0 ? 20.0 : 6.0;
    st.strokes_m = m.base_strokes();
    for (int i = 0; i < m.num_nodes(); ++i) {
      const Vec3& x = m.geometry().nodes_m[i];
      st.strokes_m[i] += amplitude[k] * std::cos(x.x() / 80.0 + k) * std::cos(x.y() / 90.0);
    }
    const twin::TwinResponse resp = twin.Apply(st.strokes_m, st.temperature_c);
    st.measured_m = twin.MeasureAveraged(resp.positions_m, 1);
    st.sigma_m = c.noise_sigma_m;
    states.push_back(st);
  }
  twin::ModelUpdateOptions o;
  o.down_cables = down;
  o.compute_covariance = true;
  const twin::ModelUpdateResult r = twin::UpdateModel(m, states, o);
  std::printf("%s\n  %s\n", r.summary.BriefReport().c_str(), r.summary.ceres_report.c_str());
  ASSERT_TRUE(r.summary.converged) << r.summary.BriefReport();
  for (size_t k = 0; k < states.size(); ++k)
    std::printf("  %s: residual RMS %.3f -> %.3f mm\n", states[k].label.c_str(), r.summary.initial_rms_m[k] * 1e3,
                r.summary.final_rms_m[k] * 1e3);
  const Eigen::VectorXd truth_c = twin::EffectiveDownLengthTruth(&twin);
  for (int j : down) {
    const double err = r.down_length_m[j] - truth_c[j];
    EXPECT_LT(std::abs(err), 4 * r.down_length_sigma_m[j] + 1e-6) << "actuator " << j << ": estimated " << r.down_length_m[j]
                                                                  << " m, truth " << truth_c[j] << " m, sigma " << r.down_length_sigma_m[j];
  }
  std::printf("  theta %.5f +- %.5f (truth 0.97000); offset (%.3f %.3f %.3f) +- (%.3f %.3f %.3f) mm (truth 0.4 -0.3 0.8)\n", r.ea_scale,
              r.ea_scale_sigma, r.reference_offset_m.x() * 1e3, r.reference_offset_m.y() * 1e3, r.reference_offset_m.z() * 1e3,
              r.reference_offset_sigma_m.x() * 1e3, r.reference_offset_sigma_m.y() * 1e3, r.reference_offset_sigma_m.z() * 1e3);
  EXPECT_LT(std::abs(r.ea_scale - 0.97), 4 * r.ea_scale_sigma + 1e-9);
  for (int k = 0; k < 3; ++k) EXPECT_LT(std::abs(r.reference_offset_m[k] - ref.offset_m[k]), 4 * r.reference_offset_sigma_m[k] + 1e-9) << k;
  // The fit is at the noise level.
  for (double rms : r.summary.final_rms_m) EXPECT_LT(rms, 1.3 * c.noise_sigma_m);
}

}  // namespace
}  // namespace fastcal::calib

namespace fastcal::calib {
namespace {

TEST(TwinModelUpdate, BadInputsAreClearErrors) {
  const models::ReflectorModel& m = Model();
  twin::ModelUpdateOptions o;
  EXPECT_THROW(twin::UpdateModel(m, {}, o), std::invalid_argument);
  twin::ObservedState st;
  st.label = "s";
  st.strokes_m = m.base_strokes();
  st.measured_m = m.geometry().nodes_m;
  o.down_cables = {m.num_nodes()};
  try {
    twin::UpdateModel(m, {st}, o);
    FAIL() << "accepted an actuator index out of range";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("out of range"), std::string::npos) << e.what();
  }
  o.down_cables = {0};
  st.measured_m.pop_back();
  EXPECT_THROW(twin::UpdateModel(m, {st}, o), std::invalid_argument);
  o.down_prior_sigma_m = 0;
  std::string why;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("down_prior_sigma_m"), std::string::npos);
}

// An updated model file ([update]: EA scale and a down-cable correction table) loads as
// the nominal model with those deviations applied (twin::ApplyDeviations), bit for bit.
TEST(Twin, AnUpdatedModelFileIsTheNominalWithTheDeviations) {
  namespace fs = std::filesystem;
  const models::ReflectorModel& m = Model();
  const std::string dir = ::testing::TempDir() + "/updated_model";
  fs::create_directories(dir);
  for (const char* f : {"model.toml", "nodes.csv", "actuators.csv", "panels.csv"})
    fs::copy_file(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/" + f, dir + "/" + f, fs::copy_options::overwrite_existing);
  twin::NetDeviations d = twin::NetDeviations::Zero(m);
  d.ea_scale.setConstant(1.0123);
  std::string csv = "id,down_length_correction_m\n";
  for (int i = 0; i < m.num_nodes(); ++i) {
    d.down_length_m[i] = 0.01 * std::sin(0.3 * i);
    csv += m.geometry().ids[i] + "," + fmt::format("{:.17g}", d.down_length_m[i]) + "\n";
  }
  { std::ofstream(dir + "/corrections.csv") << csv; }
  { std::ofstream(dir + "/model.toml", std::ios::app) << "\n[update]\nea_scale = 1.0123\ndown_length_corrections = \"corrections.csv\"\n"; }
  const models::ReflectorModel u = models::ReflectorModel::Load(dir + "/model.toml");
  const models::ReflectorModel e = twin::ApplyDeviations(m, d, "expected");
  ASSERT_EQ(u.structure().cables.size(), e.structure().cables.size());
  for (size_t k = 0; k < e.structure().cables.size(); ++k) {
    EXPECT_EQ(u.structure().cables[k].unstressed_length_m, e.structure().cables[k].unstressed_length_m) << k;
    EXPECT_EQ(u.structure().cables[k].ea_n, e.structure().cables[k].ea_n) << k;
  }
  EXPECT_EQ(u.base_strokes(), m.base_strokes());
  EXPECT_NE(u.hash(), m.hash());
  // A correction table with an unknown id: the file and line.
  { std::ofstream(dir + "/corrections.csv") << "id,down_length_correction_m\nNOPE,0\n"; }
  try {
    models::ReflectorModel::Load(dir + "/model.toml");
    FAIL() << "accepted an unknown actuator";
  } catch (const std::runtime_error& ex) {
    EXPECT_NE(std::string(ex.what()).find("corrections.csv: line 2: unknown actuator id 'NOPE'"), std::string::npos) << ex.what();
  }
}

}  // namespace
}  // namespace fastcal::calib
