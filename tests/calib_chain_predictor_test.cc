// The temperature-chain predictor (calib/chain_predictor.h): exact on polynomials of its
// degree, the latest entry's values where a node's status changes, refusals; and on the
// bundled model, a closer start than the entry before it, from which the calibration
// converges to the same strokes.
#include "calib/chain_predictor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>

namespace fastcal::calib {
namespace {

const models::ReflectorModel& Model() {
  static const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  return m;
}

// A synthetic entry of the model's sizes whose strokes and displacements are
// f(T) = a + b T + c T^2 (per component, distinct coefficients).
CalibrationResult Synthetic(const models::ReflectorModel& m, double t, double c2) {
  CalibrationResult r;
  r.temperature_c = t;
  const int na = m.num_nodes(), n = m.structure().num_free_dofs();
  r.strokes_m.resize(na);
  r.state.u.resize(n);
  for (int i = 0; i < na; ++i) r.strokes_m[i] = 1e-3 * i + 2e-4 * t + c2 * t * t;
  for (int k = 0; k < n; ++k) r.state.u[k] = -1e-5 * k + 3e-4 * t - c2 * t * t;
  r.status.assign(na, NodeStatus::kTracking);
  r.stress_cable.assign(na, -1);
  r.stress_follows.assign(na, 0);
  return r;
}

TEST(CalibChainPredictor, LinearFromTwoAndQuadraticFromThreeAreExactOnTheirPolynomials) {
  const models::ReflectorModel& m = Model();
  // Linear data: two entries extrapolate it exactly (to round-off).
  const CalibrationResult a = Synthetic(m, 0, 0), b = Synthetic(m, 5, 0), want = Synthetic(m, 10, 0);
  CalibrationResult p = ExtrapolateAlongTemperature(m.structure(), {&a, &b}, 10.0);
  EXPECT_EQ(p.temperature_c, 10.0);
  EXPECT_LE((p.strokes_m - want.strokes_m).lpNorm<Eigen::Infinity>(), 1e-14);
  EXPECT_LE((p.state.u - want.state.u).lpNorm<Eigen::Infinity>(), 1e-14);
  // Quadratic data on an uneven spacing: three entries exact, two not (by c (T - T1)(T - T2)).
  const double c2 = 1e-5;
  const CalibrationResult q0 = Synthetic(m, -10, c2), q1 = Synthetic(m, -5, c2), q2 = Synthetic(m, 5, c2), qw = Synthetic(m, 15, c2);
  p = ExtrapolateAlongTemperature(m.structure(), {&q0, &q1, &q2}, 15.0);
  EXPECT_LE((p.strokes_m - qw.strokes_m).lpNorm<Eigen::Infinity>(), 1e-14);
  EXPECT_LE((p.state.u - qw.state.u).lpNorm<Eigen::Infinity>(), 1e-14);
  p = ExtrapolateAlongTemperature(m.structure(), {&q1, &q2}, 15.0);
  EXPECT_NEAR((p.strokes_m - qw.strokes_m).cwiseAbs().maxCoeff(), c2 * (15 + 5) * (15 - 5), 1e-14);
  // One entry: itself, at the new temperature.
  p = ExtrapolateAlongTemperature(m.structure(), {&q2}, 15.0);
  EXPECT_EQ(p.strokes_m, q2.strokes_m);
  EXPECT_EQ(p.temperature_c, 15.0);
}

TEST(CalibChainPredictor, ANodeWhoseStatusChangesOrThatIsHeldAtAStrokeLimitKeepsTheLatestValues) {
  const models::ReflectorModel& m = Model();
  const fem::Structure& st = m.structure();
  CalibrationResult a = Synthetic(m, 0, 0), b = Synthetic(m, 5, 0);
  b.status[7] = NodeStatus::kMinTension;  // released between the two entries
  a.status[9] = b.status[9] = NodeStatus::kMaxStroke;
  a.status[11] = b.status[11] = NodeStatus::kMinTension;  // released in both: extrapolated
  const CalibrationResult want = Synthetic(m, 10, 0);
  const CalibrationResult p = ExtrapolateAlongTemperature(st, {&a, &b}, 10.0);
  for (const int i : {7, 9}) {
    EXPECT_EQ(p.strokes_m[i], b.strokes_m[i]) << i;
    for (int c = 0; c < 3; ++c) EXPECT_EQ(p.state.u[st.Dof(i, c)], b.state.u[st.Dof(i, c)]) << i;
  }
  EXPECT_NEAR(p.strokes_m[11], want.strokes_m[11], 1e-14);
  EXPECT_NEAR(p.strokes_m[8], want.strokes_m[8], 1e-14);
  EXPECT_EQ(p.status, b.status);
}

TEST(CalibChainPredictor, RefusesNoEntryMismatchedSizesAndRepeatedTemperatures) {
  const models::ReflectorModel& m = Model();
  const CalibrationResult a = Synthetic(m, 0, 0), b = Synthetic(m, 0, 0);
  CalibrationResult c = Synthetic(m, 5, 0);
  c.strokes_m.resize(3);
  EXPECT_THROW(ExtrapolateAlongTemperature(m.structure(), {}, 1.0), std::invalid_argument);
  EXPECT_THROW(ExtrapolateAlongTemperature(m.structure(), {&a, &b}, 1.0), std::invalid_argument);
  EXPECT_THROW(ExtrapolateAlongTemperature(m.structure(), {&a, &c}, 1.0), std::invalid_argument);
}

// Old strokes o(T) with a cubic part that no two- or three-point extrapolation follows.
std::vector<double> OldStrokes(int na, double t) {
  std::vector<double> o(na);
  for (int i = 0; i < na; ++i) o[i] = 0.5e-3 * i + 1e-4 * t + 3e-6 * t * t + 2e-7 * (i % 5 + 1) * t * t * t;
  return o;
}

TEST(CalibChainPredictor, WithTheOldChainTheModelChangeIsExtrapolatedAndAddedToTheOldEntry) {
  const models::ReflectorModel& m = Model();
  const fem::Structure& st = m.structure();
  const int na = m.num_nodes();
  // New = old + a model change linear in T (exactly extrapolated by two entries): the
  // start's strokes are the new entry's to round-off, though old and new are cubic.
  const double ts[3] = {0, 5, 10};
  std::vector<std::vector<double>> o;
  std::vector<CalibrationResult> nw;
  for (const double t : ts) {
    o.push_back(OldStrokes(na, t));
    CalibrationResult r = Synthetic(m, t, 0);
    for (int i = 0; i < na; ++i) r.strokes_m[i] = o.back()[i] + 1e-3 + 2e-5 * t;
    nw.push_back(r);
  }
  std::vector<std::int8_t> tracking(na, static_cast<std::int8_t>(NodeStatus::kTracking));
  std::vector<std::int8_t> released = tracking;
  released[13] = static_cast<std::int8_t>(NodeStatus::kMinTension);  // the old node 13 releases at 10 C
  const CalibrationResult p = ExtrapolateWithOldChain(st, {&nw[0], &nw[1]}, {o[0].data(), o[1].data(), o[2].data()},
                                                      {tracking.data(), tracking.data(), released.data()}, 10.0);
  EXPECT_EQ(p.temperature_c, 10.0);
  const CalibrationResult plain = ExtrapolateAlongTemperature(st, {&nw[0], &nw[1]}, 10.0);
  double worst = 0;
  for (int i = 0; i < na; ++i) {
    if (i == 13) continue;
    worst = std::max(worst, std::abs(p.strokes_m[i] - nw[2].strokes_m[i]));
    // A tracking node's displacements: the new extrapolation's (on the target).
    for (int c = 0; c < 3; ++c) EXPECT_EQ(p.state.u[st.Dof(i, c)], plain.state.u[st.Dof(i, c)]) << i;
  }
  {
    // Node 13, released at 10 C: the latest entry's position moved radially by minus its stroke change.
    const double move = o[2][13] - o[1][13];
    const Vec3 radial = nw[1].state.Position(st, 13).normalized();
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(p.state.u[st.Dof(13, c)], nw[1].state.u[st.Dof(13, c)] - move * radial[c], 1e-15);
  }
  EXPECT_LE(worst, 1e-14);
  // The plain extrapolation misses the old chain's cubic part.
  EXPECT_GT((plain.strokes_m - nw[2].strokes_m).lpNorm<Eigen::Infinity>(), 1e-5);
  // Node 13 (its old status changes at 10 C): the latest new entry plus the old change
  // since it, with the old status.
  EXPECT_NEAR(p.strokes_m[13], nw[1].strokes_m[13] + (o[2][13] - o[1][13]), 1e-15);
  EXPECT_EQ(p.status[13], NodeStatus::kMinTension);
  EXPECT_EQ(p.stress_cable[13], -1);
  for (int i = 0; i < na; ++i)
    if (i != 13) {
      EXPECT_EQ(p.status[i], nw[1].status[i]) << i;
    }
  // A node held at a stroke limit in the new chain keeps its stroke.
  nw[0].status[21] = nw[1].status[21] = NodeStatus::kMaxStroke;
  const CalibrationResult q = ExtrapolateWithOldChain(st, {&nw[0], &nw[1]}, {o[0].data(), o[1].data(), o[2].data()},
                                                      {tracking.data(), tracking.data(), tracking.data()}, 10.0);
  EXPECT_EQ(q.strokes_m[21], nw[1].strokes_m[21]);
  // Refusals: the wrong number of old rows.
  EXPECT_THROW(ExtrapolateWithOldChain(st, {&nw[0], &nw[1]}, {o[0].data(), o[1].data()}, {tracking.data(), tracking.data()}, 10.0),
               std::invalid_argument);
}

TEST(CalibChainPredictor, OnTheModelTheExtrapolatedStartIsCloserAndGivesTheSameStrokes) {
  const models::ReflectorModel& m = Model();
  const Paraboloid para(models::ParaboloidOf(m.config()), 60.0, 19.0);
  VirtualCalibrator cal(m);
  std::vector<CalibrationResult> chain;
  chain.push_back(cal.Calibrate(para.axis(), 0.0));
  for (const double t : {5.0, 10.0, 15.0}) chain.push_back(cal.Calibrate(para.axis(), t, &chain.back()));
  for (const auto& r : chain) ASSERT_TRUE(r.report.converged) << r.report.BriefReport();
  // 15 C from the entry before (the plain warm start) and from the extrapolations.
  const CalibrationResult& exact = chain[3];
  const CalibrationResult lin = ExtrapolateAlongTemperature(m.structure(), {&chain[1], &chain[2]}, 15.0);
  const CalibrationResult quad = ExtrapolateAlongTemperature(m.structure(), {&chain[0], &chain[1], &chain[2]}, 15.0);
  const double d_plain = (chain[2].strokes_m - exact.strokes_m).lpNorm<Eigen::Infinity>();
  const double d_lin = (lin.strokes_m - exact.strokes_m).lpNorm<Eigen::Infinity>();
  const double d_quad = (quad.strokes_m - exact.strokes_m).lpNorm<Eigen::Infinity>();
  std::printf("stroke error of the start at 15 C: plain %.3g m, linear %.3g m, quadratic %.3g m\n", d_plain, d_lin, d_quad);
  EXPECT_LT(d_lin, 0.1 * d_plain);
  EXPECT_LT(d_quad, 0.5 * d_lin);
  VirtualCalibrator fresh(m);
  const CalibrationResult from_quad = fresh.Calibrate(para.axis(), 15.0, &quad);
  ASSERT_TRUE(from_quad.report.converged) << from_quad.report.BriefReport();
  EXPECT_EQ(from_quad.status, exact.status);
  // Both solutions meet the shape to 1e-7 m (measured ~1e-13 m): their strokes agree far below the tolerance.
  EXPECT_LE((from_quad.strokes_m - exact.strokes_m).lpNorm<Eigen::Infinity>(), 1e-9);
  EXPECT_LE(from_quad.report.iterations, exact.report.iterations);
  std::printf("Newton iterations at 15 C: %d from the entry before, %d from the quadratic extrapolation\n", exact.report.iterations,
              from_quad.report.iterations);
}

}  // namespace
}  // namespace fastcal::calib
