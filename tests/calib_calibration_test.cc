// Virtual calibration on the bundled FAST model: exactness, the forward re-solve,
// the geometric stroke, the safety limits over a sweep, and continuity.
#include "calib/calibration.h"
#include "fem/elements.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>

namespace fastcal::calib {
namespace {

const models::ReflectorModel& Model() {
  static const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  return m;
}

TEST(CalibCalibration, ZenithParaboloidAtT0IsExactAndReproducedByAForwardSolve) {
  const models::ReflectorModel& m = Model();
  VirtualCalibrator cal(m);
  const Paraboloid p(models::ParaboloidOf(m.config()), 0.0, 0.0);
  const CalibrationResult r = cal.Calibrate(p.axis(), 20.0);
  ASSERT_TRUE(r.report.converged) << r.report.BriefReport();
  EXPECT_TRUE(r.report.safe);
  EXPECT_TRUE(r.report.released.empty());
  EXPECT_EQ(r.report.aperture_nodes, 706);
  // Every controlled node on its target within 1e-6 m.
  const TargetSurface target(p, m.geometry().nodes_m);
  double worst = 0;
  for (int i = 0; i < m.num_nodes(); ++i) worst = std::max(worst, std::abs(target.ShapeError(i, r.state.Position(m.structure(), i))));
  EXPECT_LE(worst, 1e-6);
  // An independent forward solve with only the final strokes, from the base state.
  fem::EquilibriumSolver solver(m.structure());
  fem::State fwd;
  const auto sum = solver.Solve(m.BaseLoadCase(), m.MakeLoadCase(r.strokes_m, 20.0), &fwd);
  ASSERT_TRUE(sum.converged) << sum.BriefReport();
  double shape_fwd = 0;
  for (int i = 0; i < m.num_nodes(); ++i) shape_fwd = std::max(shape_fwd, std::abs(target.ShapeError(i, fwd.Position(m.structure(), i))));
  EXPECT_LE(shape_fwd, 1e-6);
  // The aperture strokes differ from S0 by about the geometric d(theta) of eq. 12: the
  // rest is the elastic part S_C (cable stretch from the changed tensions).
  const Eigen::VectorXd sg = target.GeometricStrokes();
  double worst_sc = 0, worst_sg = 0;
  for (int i = 0; i < m.num_nodes(); ++i)
    if (target.in_aperture(i)) {
      worst_sc = std::max(worst_sc, std::abs(r.strokes_m[i] - m.base_strokes()[i] - sg[i]));
      worst_sg = std::max(worst_sg, std::abs(sg[i]));
    }
  std::printf("zenith at T0: %s\n  largest |S - S0 - S_G| over the 706 aperture nodes %.4f m (|S_G| up to %.3f m)\n",
              r.report.BriefReport().c_str(), worst_sc, worst_sg);
  EXPECT_LT(worst_sc, 0.1 * worst_sg);
}

TEST(CalibCalibration, SweepOfApexesAndTemperaturesIsConvergedAndSafe) {
  const models::ReflectorModel& m = Model();
  VirtualCalibrator cal(m);
  const double zeniths[] = {0, 10, 20, 26.4, 30, 35, 40};
  for (const double t : {-10.0, 20.0, 40.0})
    for (const double az : {0.0, 250.0}) {
      CalibrationResult prev;
      for (size_t k = 0; k < std::size(zeniths); ++k) {
        const Paraboloid p(models::ParaboloidOf(m.config()), az, zeniths[k]);
        const CalibrationResult r = cal.Calibrate(p.axis(), t, k ? &prev : nullptr);
        std::printf(
            "T %5.1f az %5.1f zen %4.1f: %zu released, RMS %.4f m (tracking %.1e m), tension %.1f..%.1f kN, "
            "main stress %.0f..%.0f MPa, strokes %.3f..%.3f m, %d Newton it, %.2f s\n",
            t, az, zeniths[k], r.report.released.size(), r.report.shape_rms_m, r.report.shape_rms_tracking_m,
            r.report.min_down_tension_n * 1e-3, r.report.max_down_tension_n * 1e-3, r.report.min_main_stress_pa * 1e-6,
            r.report.max_main_stress_pa * 1e-6, r.report.min_stroke_m, r.report.max_stroke_m, r.report.iterations, r.report.time_s);
        ASSERT_TRUE(r.report.converged) << r.report.BriefReport();
        EXPECT_TRUE(r.report.safe) << fmt::format("{}", fmt::join(r.report.violations, "; "));
        EXPECT_LE(r.report.max_shape_error_m, 1e-6);
        const TargetSurface target(p, m.geometry().nodes_m);
        for (const ReleasedNode& rn : r.report.released) {
          if (zeniths[k] <= 26.0 && t == 20.0) {
            EXPECT_FALSE(target.in_aperture(rn.node)) << m.geometry().ids[rn.node] << " released at zenith " << zeniths[k];
          }
          if (zeniths[k] >= 30.0) {
            // At large zenith angles the released nodes lie on the rim side: toward the
            // axis's tilt and far out on the net.
            const Vec3& x = m.geometry().nodes_m[rn.node];
            const Vec3 tilt(p.axis().x(), p.axis().y(), 0);
            EXPECT_GT(x.head<2>().dot(tilt.head<2>()), 0) << m.geometry().ids[rn.node];
            EXPECT_GT(x.head<2>().norm(), 150.0) << m.geometry().ids[rn.node];
          }
        }
        prev = r;
      }
    }
}

// At -10 C the apex (222.015, 23.610) of the default layout stretches the main cable
// B410-B411, just outside the aperture rim, to 970.6 MPa with every node tracking (the
// first full database stored it unsafe). The active set must release its ends and hold
// the cable at the allowable 930 MPa, keep every aperture node on the paraboloid, and
// end safe.
TEST(CalibCalibration, MainCableAboveTheAllowableStressIsHeldAtItByReleasingItsEnds) {
  const models::ReflectorModel& m = Model();
  const auto& cfg = m.config();
  VirtualCalibrator cal(m);
  const Paraboloid p(models::ParaboloidOf(cfg), 222.0153481173698, 23.60993805892314);
  const CalibrationResult r = cal.Calibrate(p.axis(), -10.0);
  ASSERT_TRUE(r.report.converged) << r.report.BriefReport();
  EXPECT_TRUE(r.report.safe) << fmt::format("{}", fmt::join(r.report.violations, "; "));
  EXPECT_LE(r.report.max_main_stress_pa, cfg.main_allowable_stress_pa * (1 + 1e-9));
  EXPECT_LE(r.report.max_shape_error_m, 1e-6);
  EXPECT_LE(r.report.verification_max_diff_m, 1e-6);
  const TargetSurface target(p, m.geometry().nodes_m);
  const fem::Structure& s = m.structure();
  int held = 0;
  for (const ReleasedNode& rn : r.report.released) {
    if (rn.limit != NodeStatus::kMaxMainStress) continue;
    ++held;
    ASSERT_GE(rn.cable, m.main_begin());
    ASSERT_LT(rn.cable, m.main_end());
    const fem::Cable& c = s.cables[rn.cable];
    EXPECT_TRUE(c.end_a == rn.node || c.end_b == rn.node);
    EXPECT_FALSE(target.in_aperture(rn.node)) << m.geometry().ids[rn.node] << " inside the aperture";
    EXPECT_EQ(r.stress_cable[rn.node], rn.cable);
    // The held cable is at the allowable stress (to the limit tolerance, 1e-3 N).
    const double l0 = fem::UnstressedLengthAt(c, -10.0, cfg.reference_temperature_c);
    const double tension = fem::EvaluateCable(r.state.Position(s, c.end_a), r.state.Position(s, c.end_b), c.ea_n, l0).tension_n;
    EXPECT_NEAR(tension, c.ea_n / cfg.e_pa * cfg.main_allowable_stress_pa, 2e-3) << m.geometry().ids[rn.node];
    std::printf("%s held at the allowable stress on %s-%s, shape error %.4f m\n", m.geometry().ids[rn.node].c_str(),
                m.geometry().ids[c.end_a].c_str(), m.geometry().ids[c.end_b].c_str(), rn.shape_error_m);
  }
  EXPECT_GE(held, 1);
}

}  // namespace
}  // namespace fastcal::calib

namespace fastcal::calib {
namespace {

// Strokes are continuous along a path of apexes: the change over an apex step
// shrinks with the step (no jumps), and it is of the size of the change of the
// geometric strokes S_G. (Strokes are not smooth everywhere: the target has a kink
// where the paraboloid meets the sphere on the aperture rim, so a node crossing the
// rim sees its stroke's slope change.) Where the released set changes, the change is
// reported and only the geometric bound is applied.
TEST(CalibCalibration, StrokesAreContinuousAlongAPathOfApexes) {
  const models::ReflectorModel& m = Model();
  VirtualCalibrator cal(m);
  const double az = 120.0, t = 20.0, h = 1.0;
  auto released_set = [](const CalibrationResult& r) {
    std::vector<int> v;
    for (const auto& rn : r.report.released) v.push_back(rn.node);
    return v;
  };
  CalibrationResult at = cal.Calibrate(Paraboloid(models::ParaboloidOf(m.config()), az, 22.0).axis(), t);
  ASSERT_TRUE(at.report.converged);
  int checked = 0;
  for (double z = 22.0; z < 30.0 - 1e-9; z += h) {
    const geometry::ParaboloidParams pp = models::ParaboloidOf(m.config());
    const Paraboloid p0(pp, az, z), ph(pp, az, z + 0.5 * h), p1(pp, az, z + h);
    const CalibrationResult half = cal.Calibrate(ph.axis(), t, &at);
    const CalibrationResult full = cal.Calibrate(p1.axis(), t, &at);
    ASSERT_TRUE(half.report.converged && full.report.converged);
    const double d_half = (half.strokes_m - at.strokes_m).lpNorm<Eigen::Infinity>();
    const double d_full = (full.strokes_m - at.strokes_m).lpNorm<Eigen::Infinity>();
    const double g_full =
        (TargetSurface(p1, m.geometry().nodes_m).GeometricStrokes() - TargetSurface(p0, m.geometry().nodes_m).GeometricStrokes())
            .lpNorm<Eigen::Infinity>();
    const bool same = released_set(at) == released_set(half) && released_set(half) == released_set(full);
    std::printf("zenith %.1f -> +%.1f deg: max |dS| %.4f m (half step %.4f m), max |dS_G| %.4f m, %zu released%s\n", z, h, d_full, d_half,
                g_full, full.report.released.size(), same ? "" : " (active set changes)");
    EXPECT_LE(d_full, 1.5 * g_full + 0.005);
    if (same) {
      EXPECT_LE(d_half, 0.7 * d_full) << "a jump: the change does not shrink with the step";
      ++checked;
    }
    at = full;
  }
  EXPECT_GE(checked, 4);
}

}  // namespace
}  // namespace fastcal::calib

#include "linalg/gmres.h"
#include "linalg/sparse_lu.h"

namespace fastcal::calib {
namespace {

// GMRES on a small unsymmetric system: without a preconditioner it converges to the
// tolerance; with the exact LU as the preconditioner in one iteration; bit-identical
// when repeated.
TEST(CalibKrylov, GmresSolvesAndAnExactPreconditionerTakesOneIteration) {
  const int n = 40;
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i) {
    a(i, i) = 4.0 + 0.1 * i;
    if (i + 1 < n) a(i, i + 1) = -1.0, a(i + 1, i) = -1.5;
    if (i + 5 < n) a(i, i + 5) = 0.3;
  }
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) b[i] = std::sin(1.0 + i);
  const Eigen::VectorXd exact = a.lu().solve(b);
  const linalg::LinearOperator op = [&](const Eigen::VectorXd& x, Eigen::VectorXd* y) { *y = a * x; };
  const linalg::LinearOperator id = [](const Eigen::VectorXd& x, Eigen::VectorXd* y) { *y = x; };
  linalg::GmresOptions o;
  o.max_iterations = n;
  o.relative_tolerance = 1e-10;
  linalg::Gmres g;
  Eigen::VectorXd x, x2;
  const linalg::GmresSummary s = g.Solve(op, id, b, o, &x);
  EXPECT_TRUE(s.converged);
  EXPECT_LE((a * x - b).norm(), 1e-9 * b.norm());
  EXPECT_LE(s.relative_residual, 1e-10);
  g.Solve(op, id, b, o, &x2);
  EXPECT_EQ((x - x2).lpNorm<Eigen::Infinity>(), 0.0);

  // The same matrix in compressed columns, factorised by fem::SparseLU.
  std::vector<int> cp(n + 1, 0), ri;
  std::vector<double> v;
  for (int c = 0; c < n; ++c) {
    for (int r = 0; r < n; ++r)
      if (a(r, c) != 0) ri.push_back(r), v.push_back(a(r, c));
    cp[c + 1] = static_cast<int>(ri.size());
  }
  linalg::SparseLU lu;
  lu.Analyze(n, cp, ri, v);
  ASSERT_TRUE(lu.Factorize(v));
  Eigen::VectorXd y;
  lu.Solve(b, &y);
  EXPECT_LE((y - exact).lpNorm<Eigen::Infinity>(), 1e-12);
  const linalg::LinearOperator m_inv = [&](const Eigen::VectorXd& r, Eigen::VectorXd* z) { lu.Solve(r, z); };
  const linalg::GmresSummary p = g.Solve(op, m_inv, b, o, &x);
  EXPECT_TRUE(p.converged);
  EXPECT_LE(p.iterations, 2);
  EXPECT_LE((x - exact).lpNorm<Eigen::Infinity>(), 1e-12);
  // A stale preconditioner (the LU of a perturbed matrix) still converges.
  std::vector<double> v_stale = v;
  for (double& e : v_stale) e *= 1.05;
  v_stale[0] += 0.5;
  ASSERT_TRUE(lu.Factorize(v_stale));
  const linalg::GmresSummary q = g.Solve(op, m_inv, b, o, &x);
  EXPECT_TRUE(q.converged);
  EXPECT_LE((x - exact).lpNorm<Eigen::Infinity>(), 1e-8);
  EXPECT_LT(q.iterations, s.iterations);
  // The zero right-hand side.
  const linalg::GmresSummary z = g.Solve(op, m_inv, Eigen::VectorXd::Zero(n), o, &x);
  EXPECT_TRUE(z.converged);
  EXPECT_EQ(x.norm(), 0.0);
}

// The Newton-Krylov solve (factorisation kept across iterations and calls, geometric
// predictor) gives the same paraboloid as a factorisation at every iteration, and a
// warm start needs no factorisation; Reset() makes a used calibrator behave exactly
// like a fresh one.
TEST(CalibCalibration, NewtonKrylovMatchesFactorisingEveryIterationAndIsDeterministic) {
  const models::ReflectorModel& m = Model();
  CalibrationOptions direct;
  direct.reuse_factorization = false;
  direct.keep_factorization_between_calls = false;
  direct.geometric_predictor = false;
  VirtualCalibrator fast(m), slow(m, direct);
  const Vec3 a0 = Paraboloid(models::ParaboloidOf(m.config()), 30.0, 20.0).axis(),
             a1 = Paraboloid(models::ParaboloidOf(m.config()), 30.0, 22.0).axis();
  const CalibrationResult f0 = fast.Calibrate(a0, 20.0), s0 = slow.Calibrate(a0, 20.0);
  ASSERT_TRUE(f0.report.converged && s0.report.converged) << f0.report.BriefReport() << "\n" << s0.report.BriefReport();
  const CalibrationResult f1 = fast.Calibrate(a1, 20.0, &f0), s1 = slow.Calibrate(a1, 20.0, &s0);
  const CalibrationResult f2 = fast.Calibrate(a1, 25.0, &f1), s2 = slow.Calibrate(a1, 25.0, &s1);
  const CalibrationResult* fr[] = {&f0, &f1, &f2};
  const CalibrationResult* sr[] = {&s0, &s1, &s2};
  for (int k = 0; k < 3; ++k) {
    const CalibrationReport& fp = fr[k]->report;
    ASSERT_TRUE(fp.converged && sr[k]->report.converged) << fp.BriefReport();
    std::printf(
        "case %d: Newton-Krylov %d it, %d factorisations, %d Krylov, %.0f ms; direct %d it, %d factorisations, "
        "%.0f ms; max |dS| %.2e m\n",
        k, fp.iterations, fp.factorizations, fp.krylov_iterations, 1e3 * fp.time_s, sr[k]->report.iterations, sr[k]->report.factorizations,
        1e3 * sr[k]->report.time_s, (fr[k]->strokes_m - sr[k]->strokes_m).lpNorm<Eigen::Infinity>());
    EXPECT_LE(fp.max_shape_error_m, 1e-7);
    EXPECT_LE(fp.equilibrium_residual_n, 1e-5);
    EXPECT_LE(fp.verification_max_diff_m, 1e-6);
    EXPECT_EQ(fr[k]->status, sr[k]->status);
    EXPECT_LE((fr[k]->strokes_m - sr[k]->strokes_m).lpNorm<Eigen::Infinity>(), 1e-6);
    EXPECT_LE((fr[k]->state.u - sr[k]->state.u).lpNorm<Eigen::Infinity>(), 1e-6);
  }
  EXPECT_EQ(f1.report.factorizations, 0);
  EXPECT_EQ(f2.report.factorizations, 0);

  // Determinism: the same call sequence on a fresh calibrator and on a used one after
  // Reset() gives bit-identical strokes and states.
  VirtualCalibrator fresh(m);
  fast.Reset();
  for (VirtualCalibrator* c : {&fresh, &fast}) {
    const CalibrationResult g0 = c->Calibrate(a0, 20.0);
    const CalibrationResult g1 = c->Calibrate(a1, 20.0, &g0);
    const CalibrationResult g2 = c->Calibrate(a1, 25.0, &g1);
    EXPECT_EQ((g0.strokes_m - f0.strokes_m).lpNorm<Eigen::Infinity>(), 0.0);
    EXPECT_EQ((g1.strokes_m - f1.strokes_m).lpNorm<Eigen::Infinity>(), 0.0);
    EXPECT_EQ((g2.strokes_m - f2.strokes_m).lpNorm<Eigen::Infinity>(), 0.0);
    EXPECT_EQ((g2.state.u - f2.state.u).lpNorm<Eigen::Infinity>(), 0.0);
    EXPECT_EQ(g2.report.verification_max_diff_m, f2.report.verification_max_diff_m);
  }
}

}  // namespace
}  // namespace fastcal::calib
