// The fixed-ear-plate model near cable B410-B411 at -10 degC (issue 17, defect 15;
// docs/reliability.md "Defect 15"). There the held cable's ends move inward until their
// down cables reach the minimum tension; before, the holder's down cable went slack
// inside Newton (the Jacobian's stroke column then describes a taut cable that is not
// there) and the continuation stalled at 0.9375 of the path with 2.2 kN of equilibrium
// residual at B410.
#include "calib/calibration.h"
#include "fem/elements.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <string>

namespace fastcal::calib {
namespace {

const models::ReflectorModel& FixedEarModel() {
  static const models::ReflectorModel m = [] {
    models::ModelConfig c = models::LoadModelConfig(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
    c.ring = models::RingModel::kFixed;
    return models::ReflectorModel::FromConfig(c);
  }();
  return m;
}

int NodeOf(const models::ReflectorModel& m, const std::string& id) {
  for (int i = 0; i < m.num_nodes(); ++i)
    if (m.geometry().ids[i] == id) return i;
  ADD_FAILURE() << "no node " << id;
  return 0;
}

// Tension [N] of the main cable joining nodes a and b in the result's state.
double MainTension(const models::ReflectorModel& m, const CalibrationResult& r, int a, int b) {
  const fem::Structure& s = m.structure();
  for (int c = m.main_begin(); c < m.main_end(); ++c) {
    const fem::Cable& mc = s.cables[c];
    if ((mc.end_a == a && mc.end_b == b) || (mc.end_a == b && mc.end_b == a))
      return fem::EvaluateCable(r.state.Position(s, a), r.state.Position(s, b), mc.ea_n,
                                fem::UnstressedLengthAt(mc, r.temperature_c, m.config().reference_temperature_c))
          .tension_n;
  }
  ADD_FAILURE() << "no main cable";
  return 0;
}

double DownTension(const models::ReflectorModel& m, const CalibrationResult& r, int i) {
  const fem::Structure& s = m.structure();
  const fem::Cable& dc = s.cables[m.down_begin() + i];
  const fem::LoadCase lc = m.MakeLoadCase(r.strokes_m, r.temperature_c);
  return fem::EvaluateCable(r.state.Position(s, i), lc.anchors_m[i], dc.ea_n,
                            fem::UnstressedLengthAt(dc, r.temperature_c, m.config().reference_temperature_c))
      .tension_n;
}

// (222, 24): the cable is held (safe), converged to the shape and verified, in far
// fewer iterations than the 93 in 22 rounds of before.
TEST(CalibFixedEar, HeldCableNearTheFixedRingConvergesSafely) {
  const models::ReflectorModel& m = FixedEarModel();
  const auto& cfg = m.config();
  VirtualCalibrator cal(m);
  const Paraboloid p(models::ParaboloidOf(cfg), 222.0, 24.0);
  const CalibrationResult r = cal.Calibrate(p.axis(), -10.0);
  ASSERT_TRUE(r.report.converged) << r.report.BriefReport();
  EXPECT_TRUE(r.report.safe) << fmt::format("{}", fmt::join(r.report.violations, "; "));
  EXPECT_LE(r.report.max_shape_error_m, 1e-12);
  EXPECT_LE(r.report.equilibrium_residual_n, cal.options().force_tolerance_n);
  EXPECT_GE(r.report.verification_max_diff_m, 0);
  EXPECT_LE(r.report.verification_max_diff_m, 1e-9);
  EXPECT_LE(r.report.max_main_stress_pa, cfg.main_allowable_stress_pa * (1 + 1e-9));
  EXPECT_LE(r.report.iterations, 40) << r.report.BriefReport();
  const int b410 = NodeOf(m, "B410"), b411 = NodeOf(m, "B411");
  // One end holds the cable at the allowable stress; the other is at the minimum down
  // tension (it has gone inward as far as a taut down cable allows).
  const double allowable_n = m.structure().cables[r.stress_cable[b411] >= 0 ? r.stress_cable[b411] : 0].ea_n / cfg.e_pa *
                             cfg.main_allowable_stress_pa;
  EXPECT_EQ(r.status[b411], NodeStatus::kMaxMainStress);
  EXPECT_EQ(r.stress_follows[b411], 0);
  EXPECT_EQ(r.status[b410], NodeStatus::kMinTension);
  EXPECT_NEAR(MainTension(m, r, b410, b411), allowable_n, 2e-3);
  EXPECT_NEAR(DownTension(m, r, b410), cfg.down_min_tension_n, 2e-3);
  std::printf("%s\n", r.report.BriefReport().c_str());
}

// (222, 23.6): with both ends of B410-B411 at the minimum down tension the cable still
// carries more than the allowable stress. The calibration converges (no stall) and
// reports the state as unsafe, naming the cable, its stress and why.
TEST(CalibFixedEar, CableThatItsEndsCannotHoldIsAConvergedUnsafeVerdict) {
  const models::ReflectorModel& m = FixedEarModel();
  const auto& cfg = m.config();
  VirtualCalibrator cal(m);
  const Paraboloid p(models::ParaboloidOf(cfg), 222.0, 23.6);
  const CalibrationResult r = cal.Calibrate(p.axis(), -10.0);
  ASSERT_TRUE(r.report.converged) << r.report.BriefReport();
  EXPECT_LE(r.report.max_shape_error_m, 1e-12);
  EXPECT_LE(r.report.equilibrium_residual_n, cal.options().force_tolerance_n);
  EXPECT_GE(r.report.verification_max_diff_m, 0);
  EXPECT_LE(r.report.verification_max_diff_m, 1e-9);
  EXPECT_FALSE(r.report.safe);
  const int b410 = NodeOf(m, "B410"), b411 = NodeOf(m, "B411");
  EXPECT_EQ(r.status[b410], NodeStatus::kMinTension);
  EXPECT_EQ(r.status[b411], NodeStatus::kMinTension);
  EXPECT_NEAR(DownTension(m, r, b410), cfg.down_min_tension_n, 2e-3);
  EXPECT_NEAR(DownTension(m, r, b411), cfg.down_min_tension_n, 2e-3);
  // The stress is above the allowable, but only just (measured 931.0 MPa; 996 MPa with
  // no limit), and it is the largest of the net.
  const int c = [&] {
    for (int k = m.main_begin(); k < m.main_end(); ++k) {
      const fem::Cable& mc = m.structure().cables[k];
      if ((mc.end_a == b410 && mc.end_b == b411) || (mc.end_a == b411 && mc.end_b == b410)) return k;
    }
    return -1;
  }();
  ASSERT_GE(c, 0);
  const double sigma_pa = MainTension(m, r, b410, b411) / (m.structure().cables[c].ea_n / cfg.e_pa);
  EXPECT_GT(sigma_pa, cfg.main_allowable_stress_pa + 1e5);
  EXPECT_LT(sigma_pa, cfg.main_allowable_stress_pa + 5e6);
  EXPECT_NEAR(r.report.max_main_stress_pa, sigma_pa, 1e-3);
  ASSERT_EQ(r.report.violations.size(), 1u) << fmt::format("{}", fmt::join(r.report.violations, "; "));
  const std::string& v = r.report.violations[0];
  EXPECT_NE(v.find(fmt::format("main-cable stress {:.1f} MPa above the allowable 930.0 MPa", sigma_pa * 1e-6)), std::string::npos) << v;
  EXPECT_NE(v.find("B410-B411"), std::string::npos) << v;
  EXPECT_NE(v.find("minimum down tension"), std::string::npos) << v;
  std::printf("%s\n%s\n", r.report.BriefReport().c_str(), v.c_str());
}

}  // namespace
}  // namespace fastcal::calib
