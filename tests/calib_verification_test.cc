// The independent verification of a calibration (VirtualCalibrator::Verify): a forward
// solve with only the strokes, from the calibrated state, with its own factorisation.
// It passes a correct calibration (agreeing with a forward solve from the base state),
// and fails wrong strokes and a state that is not the strokes' equilibrium.
#include "calib/calibration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

namespace fastcal::calib {
namespace {

const models::ReflectorModel& Model() {
  static const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  return m;
}

double LargestNodeDifference(const fem::Structure& s, const fem::State& a, const fem::State& b) {
  double worst = 0;
  for (int i = 0; i < static_cast<int>(s.nodes.size()); ++i) worst = std::max(worst, (a.Position(s, i) - b.Position(s, i)).norm());
  return worst;
}

TEST(CalibVerification, PassesACalibrationAndFailsWrongStrokesOrAWrongState) {
  const models::ReflectorModel& m = Model();
  VirtualCalibrator cal(m);
  const Paraboloid p(models::ParaboloidOf(m.config()), 60.0, 15.0);
  const CalibrationResult r = cal.Calibrate(p.axis(), 20.0);
  ASSERT_TRUE(r.report.converged) << r.report.BriefReport();
  EXPECT_GE(r.report.verification_iterations, 1);
  EXPECT_GE(r.report.verification_max_diff_m, 0.0);
  EXPECT_LE(r.report.verification_max_diff_m, 1e-9);

  // The calibrated state is the forward solution from the base state too (the path a
  // real net takes from its rest state), to far below the verification tolerance.
  fem::EquilibriumSolver solver(m.structure());
  fem::State from_base;
  const auto sum = solver.Solve(m.BaseLoadCase(), m.MakeLoadCase(r.strokes_m, 20.0), &from_base);
  ASSERT_TRUE(sum.converged) << sum.BriefReport();
  EXPECT_LE(LargestNodeDifference(m.structure(), from_base, r.state), 1e-9);

  // Wrong strokes: one aperture actuator 0.1 mm off moves its node by about that much.
  int node = -1;
  const TargetSurface target(p, m.geometry().nodes_m);
  for (int i = 0; i < m.num_nodes() && node < 0; ++i)
    if (target.in_aperture(i)) node = i;
  ASSERT_GE(node, 0);
  CalibrationResult wrong = r;
  wrong.strokes_m[node] += 1e-4;
  EXPECT_FALSE(cal.Verify(&wrong));
  EXPECT_GT(wrong.report.verification_max_diff_m, 1e-5);
  EXPECT_NE(wrong.report.message.find("independent forward solve differs"), std::string::npos) << wrong.report.message;

  // A wrong state (one node moved by 10 um) with the right strokes.
  CalibrationResult moved = r;
  moved.state.u[m.structure().Dof(node, 2)] += 1e-5;
  EXPECT_FALSE(cal.Verify(&moved));
  EXPECT_GT(moved.report.verification_max_diff_m, 1e-6);

  // The calibrator is unharmed: the correct result still verifies, to the same figure.
  CalibrationResult again = r;
  EXPECT_TRUE(cal.Verify(&again));
  EXPECT_LE(again.report.verification_max_diff_m, 1e-9);

  CalibrationResult bad = r;
  bad.strokes_m.resize(3);
  EXPECT_THROW(cal.Verify(&bad), std::invalid_argument);
}

}  // namespace
}  // namespace fastcal::calib
