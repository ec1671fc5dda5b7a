// The survey measurement format (docs/measurements.md): write/read round trip, every
// user error a clear message naming the file and line, and the survey-frame
// transformation recovered from known rotation, shift and scale to the noise.
#include "twin/measurements.h"
#include "twin/model_update.h"
#include "twin/site_calibration.h"

#include "util/file.h"
#include "util/random.h"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <cmath>
#include <fstream>
#include <functional>

namespace fastcal::twin {
namespace {

const models::ReflectorModel& Model() {
  models::LoadOptions o;
  o.form_find = false;
  static const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml", o);
  return m;
}

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

// A survey of the nominal node positions, every 50th actuator's lower end a reference,
// seen through x_survey = (R^T (x - t)) / scale plus N(0, sigma^2) per coordinate.
Survey Synthetic(const Eigen::Matrix3d& rotation, const Vec3& t, double scale, double sigma, SurveyFrame frame) {
  const auto& m = Model();
  util::SeededRandom rng(7, 1);
  Survey s;
  s.state.temperature_c = 20;
  s.state.strokes_file = "commanded.csv";
  s.state.strokes_sha256 = util::Sha256Hex("id,stroke_m\n");
  s.state.frame = frame;
  auto add = [&](bool ref, int i, const Vec3& x) {
    SurveyRow r;
    r.reference = ref;
    r.index = i;
    r.position_m = rotation.transpose() * (x - t) / scale;
    for (int k = 0; k < 3; ++k) r.position_m[k] += sigma * rng.Normal();
    r.sigma_m = sigma > 0 ? sigma : 1e-4;
    r.epoch_utc = "2026-12-17T10:00:00.5Z";
    r.ambient_temperature_c = 19.5;
    r.station = "TS1";
    s.rows.push_back(r);
  };
  for (int i = 0; i < m.num_nodes(); ++i) add(false, i, m.geometry().nodes_m[i]);
  for (int i = 0; i < m.num_nodes(); i += 50) add(true, i, m.geometry().actuator_lower_m[i]);
  return s;
}

TEST(TwinMeasurements, RoundTripIsBitForBit) {
  const auto& m = Model();
  Survey s = Synthetic(Eigen::Matrix3d::Identity(), Vec3::Zero(), 1, 1e-3, SurveyFrame::kRigid);
  s.state.paraboloid = true;
  s.state.apex_azimuth_deg = 269.29;
  s.state.apex_zenith_deg = 26.41;
  const std::string text = SurveyCsv(s, m);
  const std::string path = Write("roundtrip.csv", text);
  const Survey r = ReadSurvey(path, m);
  EXPECT_EQ(r.sha256, util::Sha256Hex(text));
  EXPECT_TRUE(r.state.paraboloid);
  EXPECT_EQ(r.state.apex_zenith_deg, 26.41);
  EXPECT_EQ(r.state.frame, SurveyFrame::kRigid);
  ASSERT_EQ(r.rows.size(), s.rows.size());
  EXPECT_EQ(r.num_references(), s.num_references());
  for (size_t k = 0; k < s.rows.size(); ++k) {
    EXPECT_EQ(r.rows[k].position_m, s.rows[k].position_m) << k;
    EXPECT_EQ(r.rows[k].index, s.rows[k].index);
    EXPECT_EQ(r.rows[k].reference, s.rows[k].reference);
  }
  EXPECT_EQ(SurveyCsv(r, m), text);
}

// twin-study --surveys-dir: an observed state written as a survey and read back gives
// the update the same positions and sigma bit for bit (the end to end through files).
TEST(TwinMeasurements, ObservationSurveyReadsBackBitForBit) {
  const auto& m = Model();
  const int n = m.num_nodes();
  util::SeededRandom rng(3, 2);
  ObservedState obs;
  obs.label = "v1";
  obs.temperature_c = 6;
  obs.sigma_m = 1.0 / 3.0 * 1e-3;  // not a short decimal
  obs.strokes_m = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < n; ++i) obs.measured_m.push_back(m.geometry().nodes_m[i] + Vec3(rng.Normal(), rng.Normal(), rng.Normal()) * 1e-3);
  const std::string strokes = Write("obs_strokes.csv", models::StrokesCsv(obs.strokes_m, m));
  SurveyState st;
  st.paraboloid = true;
  st.apex_azimuth_deg = 270.37, st.apex_zenith_deg = 24.28;
  st.strokes_file = "obs_strokes.csv";
  st.strokes_sha256 = FileSha256(strokes);
  st.frame = SurveyFrame::kRigid;  // overridden: the observation is in the stations' frame as given
  const std::string path = Write("obs_survey.csv", SurveyCsv(SurveyOfObservation(obs, m, st), m));
  const Survey back = ReadSurvey(path, m, strokes);
  EXPECT_EQ(back.state.frame, SurveyFrame::kIdentity);
  EXPECT_EQ(back.state.temperature_c, 6);
  EXPECT_EQ(back.num_nodes(), n);
  EXPECT_EQ(back.num_references(), 0);
  const ModelFrameNodes nodes = NodesInModelFrame(back, FitSurveyFrame(back, m), m);
  ASSERT_EQ(static_cast<int>(nodes.nodes.size()), n);
  for (int i = 0; i < n; ++i) {
    ASSERT_EQ(nodes.position_m[i], obs.measured_m[i]) << "node " << i;
    ASSERT_EQ(nodes.sigma_m[i], obs.sigma_m);
  }
  // A subset of targets: only those rows.
  obs.nodes = {5, 17, 2000};
  const Survey part = SurveyOfObservation(obs, m, st);
  ASSERT_EQ(part.rows.size(), 3u);
  EXPECT_EQ(part.rows[2].index, 2000);
  obs.measured_m.pop_back();
  EXPECT_THROW(SurveyOfObservation(obs, m, st), std::invalid_argument);
}

TEST(TwinMeasurements, FrameRecoveredFromKnownRotationShiftAndScale) {
  const auto& m = Model();
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(2e-3, Vec3(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
  const Vec3 t(0.12, -0.034, 0.056);
  const double scale = 1 + 40e-6, sigma = 1e-3;
  const Survey s = Synthetic(rot, t, scale, sigma, SurveyFrame::kSimilarity);
  const SurveyFrameFit f = FitSurveyFrame(s, m);
  const int k = s.num_references();
  ASSERT_EQ(f.references, k);
  // Recovery to the noise: a point at the references' spread (~300 m) moves by about
  // sigma / sqrt(k); allow 5 of those.
  const double tol_m = 5 * sigma / std::sqrt(k);
  EXPECT_LT(Eigen::AngleAxisd(f.rotation.transpose() * rot).angle() * 300, tol_m);
  EXPECT_LT(std::abs(f.scale - scale) * 300, tol_m);
  double worst = 0;
  for (const int i : {0, 700, 1500, 2225}) worst = std::max(worst, (f.Apply(s.rows[i].position_m) - m.geometry().nodes_m[i]).norm());
  EXPECT_LT(worst, 5 * sigma);
  // Residual RMS of a 3D point: sigma sqrt(3 (k - 7/3) / k) in expectation.
  EXPECT_NEAR(f.rms_m, sigma * std::sqrt(3.0), 0.3 * sigma);
  // Without noise: exact to rounding.
  const SurveyFrameFit e = FitSurveyFrame(Synthetic(rot, t, scale, 0, SurveyFrame::kSimilarity), m);
  EXPECT_LT(e.max_m, 1e-9);
  EXPECT_NEAR(e.scale, scale, 1e-12);
  EXPECT_LT((e.translation_m - t).norm(), 1e-9);
  // A rigid fit of a scaled survey leaves the scale in its residuals (40 ppm of ~300 m).
  Survey rigid = Synthetic(rot, t, scale, 0, SurveyFrame::kRigid);
  EXPECT_GT(FitSurveyFrame(rigid, m).max_m, 1e-3);
  // Identity: the residuals of the reference rows, nothing estimated.
  const SurveyFrameFit id = FitSurveyFrame(Synthetic(rot, t, scale, 0, SurveyFrame::kIdentity), m);
  EXPECT_EQ(id.scale, 1);
  EXPECT_GT(id.max_m, 0.1);
  // Node positions in the model frame.
  const ModelFrameNodes nodes = NodesInModelFrame(s, f, m);
  EXPECT_EQ(nodes.nodes.size(), static_cast<size_t>(m.num_nodes()));
  EXPECT_LT((nodes.position_m[42] - m.geometry().nodes_m[42]).norm(), 5 * sigma);
}

// Reads `text` with `edit` applied to a valid file and expects a message containing
// every one of `needles`.
void ExpectError(const std::string& name, const std::function<void(std::string*)>& edit, const std::vector<std::string>& needles,
                 const std::string& strokes_path = "") {
  const auto& m = Model();
  std::string text = SurveyCsv(Synthetic(Eigen::Matrix3d::Identity(), Vec3::Zero(), 1, 1e-3, SurveyFrame::kRigid), m);
  edit(&text);
  const std::string path = Write(name, text);
  try {
    ReadSurvey(path, m, strokes_path);
    FAIL() << name << ": accepted";
  } catch (const std::runtime_error& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find(path), std::string::npos) << w;
    for (const auto& n : needles) EXPECT_NE(w.find(n), std::string::npos) << name << ": '" << n << "' not in: " << w;
  }
}

void ReplaceFirst(std::string* s, const std::string& from, const std::string& to) {
  const auto p = s->find(from);
  ASSERT_NE(p, std::string::npos) << from;
  s->replace(p, from.size(), to);
}

// Line of the first node row: the format line, state, temperature, strokes file, hash,
// frame, column names.
constexpr int kFirstRow = 8;

TEST(TwinMeasurements, UserErrorsNameTheFileAndLine) {
  const std::string id0 = Model().geometry().ids[0], id1 = Model().geometry().ids[1];
  ExpectError("unknown.csv", [&](std::string* t) { ReplaceFirst(t, "node," + id0 + ",", "node,NOPE,"); },
              {"line 8", "unknown node id 'NOPE'"});
  ExpectError("dup.csv", [&](std::string* t) { ReplaceFirst(t, "node," + id1 + ",", "node," + id0 + ","); },
              {"line 9", "measured twice", "line 8"});
  ExpectError("nan.csv",
              [&](std::string* t) {
                const auto p = t->find("node," + id0 + ",") + 6 + id0.size();
                t->replace(p, t->find(',', p) - p, "nan");
              },
              {"line 8", "x_m 'nan' is not a finite number"});
  ExpectError("temp.csv", [](std::string* t) { ReplaceFirst(t, "# temperature_c,20", "# temperature_c,95"); }, {"line 3", "temperature_c"});
  ExpectError("version.csv", [](std::string* t) { ReplaceFirst(t, "# fastcal-measurements,1", "# fastcal-measurements,2"); },
              {"line 1", "format version 1"});
  ExpectError("sigma.csv", [&](std::string* t) { ReplaceFirst(t, "0.001,2026", "-0.001,2026"); }, {"line 8", "sigma_m"});
  ExpectError("epoch.csv", [](std::string* t) { ReplaceFirst(t, "2026-12-17T10:00:00.5Z", "17/12/2026"); }, {"line 8", "epoch_utc"});
  ExpectError("cells.csv", [](std::string* t) { ReplaceFirst(t, ",TS1\n", "\n"); }, {"line 8", "8 cells"});
  ExpectError("frame.csv",
              [](std::string* t) {
                // Keep 2 reference rows only.
                int kept = 0;
                std::string out;
                std::istringstream in(*t);
                for (std::string l; std::getline(in, l);)
                  if (l.rfind("reference,", 0) != 0 || kept++ < 2) out += l + "\n";
                *t = out;
              },
              {"line 6", "at least 3 reference targets", "has 2"});
  // The commanded strokes file: its hash must match.
  const std::string strokes = Write("commanded.csv", "id,stroke_m\n");
  const std::string other = Write("other.csv", "id,stroke_m\nA,0\n");
  ExpectError(
      "hash.csv", [](std::string*) {}, {"line 5", "does not match", other}, other);
  EXPECT_NO_THROW(
      ReadSurvey(Write("ok.csv", SurveyCsv(Synthetic(Eigen::Matrix3d::Identity(), Vec3::Zero(), 1, 1e-3, SurveyFrame::kRigid), Model())),
                 Model(), strokes));
  static_assert(kFirstRow == 8);
}

TEST(TwinMeasurements, CollinearReferencesAreRefused) {
  Survey s = Synthetic(Eigen::Matrix3d::Identity(), Vec3::Zero(), 1, 0, SurveyFrame::kRigid);
  const Vec3 p0 = Model().geometry().actuator_lower_m[0];
  int k = 0;
  for (auto& r : s.rows)
    if (r.reference) r.index = 0, r.position_m = p0 + Vec3(1, 2, 3) * (k++) * 1e-9;  // all at one point
  EXPECT_THROW(FitSurveyFrame(s, Model()), std::runtime_error);
}

// One site-calibration round on a survey: known radial errors give the radial rule's
// strokes; unmeasured nodes are held; below epsilon the commanded strokes are kept.
TEST(TwinMeasurements, SiteCalibrationRoundOnASurvey) {
  const auto& m = Model();
  const int n = m.num_nodes();
  const double r = m.config().sphere_radius_m;
  ModelFrameNodes nodes;
  nodes.position_m.resize(n);
  nodes.measured.assign(n, true);
  nodes.sigma_m.assign(n, 1e-3);
  Eigen::VectorXd err(n);
  for (int i = 0; i < n; ++i) {
    err[i] = 0.01 * std::sin(0.37 * i);  // +-10 mm radial
    nodes.position_m[i] = m.geometry().nodes_m[i].normalized() * (r + err[i]);
  }
  nodes.measured[5] = nodes.measured[77] = false;
  const Eigen::VectorXd s = Eigen::VectorXd::Constant(n, 0.1);
  SiteCalibrationOptions o;
  o.gain = 0.8;
  const SiteRoundResult res = SiteCalibrationRound(m, nullptr, nodes, s, o);
  EXPECT_FALSE(res.converged);
  EXPECT_EQ(res.measured, n - 2);
  EXPECT_EQ(res.not_measured, (std::vector<int>{5, 77}));
  EXPECT_EQ(res.next_strokes_m[5], 0.1);
  EXPECT_EQ(res.next_strokes_m[77], 0.1);
  double ss = 0;
  for (int i = 0; i < n; ++i) {
    if (i == 5 || i == 77) continue;
    ss += err[i] * err[i];
    EXPECT_NEAR(res.shape_error_m[i], err[i], 1e-9);
    const double ar = m.actuator_axis(i).dot(m.geometry().nodes_m[i].normalized());
    EXPECT_NEAR(res.next_strokes_m[i], std::clamp(0.1 - 0.8 * err[i] / ar, m.config().stroke_min_m, m.config().stroke_max_m), 1e-12);
  }
  EXPECT_NEAR(res.measured_rms_m, std::sqrt(ss / (n - 2)), 1e-12);
  EXPECT_TRUE(std::isnan(res.shape_error_m[5]));
  // Below epsilon: converged, the commanded strokes are the recorded ones.
  o.tolerance_m = 0.05;
  const SiteRoundResult done = SiteCalibrationRound(m, nullptr, nodes, s, o);
  EXPECT_TRUE(done.converged);
  EXPECT_EQ(done.next_strokes_m, s);
  // Nothing measured: refused.
  nodes.measured.assign(n, false);
  EXPECT_THROW(SiteCalibrationRound(m, nullptr, nodes, s, o), std::invalid_argument);
}

}  // namespace
}  // namespace fastcal::twin
