// The reduced preconditioner of the coupled Jacobian (calib/reduced_preconditioner.h)
// on the bundled FAST model at a calibrated state: M^-1 is the exact inverse of M (J
// with the stroke columns' tangential parts removed), GMRES on J with it converges in a
// few iterations, released rows are met exactly, and a held main cable is refused.
#include "calib/calibration.h"
#include "calib/coupled_system.h"
#include "calib/reduced_preconditioner.h"
#include "linalg/gmres.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

namespace fastcal::calib {
namespace {

const models::ReflectorModel& Model() {
  static const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  return m;
}

// J(r, c), 0 outside the pattern.
double Entry(const CoupledSystem& sys, int r, int c) {
  for (int p = sys.col_ptr()[c]; p < sys.col_ptr()[c + 1]; ++p)
    if (sys.row_idx()[p] == r) return sys.values()[p];
  return 0;
}

struct Fixture {
  const models::ReflectorModel& m = Model();
  const Paraboloid para{models::ParaboloidOf(m.config()), 60.0, 15.0};
  const TargetSurface to{para, m.geometry().nodes_m};
  const BlendedTarget target{nullptr, &to, 1.0};
  CalibrationResult r;
  CoupledSystem sys{m, CalibrationOptions().shape_weight_n_per_m};
  Fixture() {
    VirtualCalibrator cal(m);
    r = cal.Calibrate(para.axis(), 20.0);
  }
  void Evaluate(const ActiveSet& as) {
    Eigen::VectorXd f;
    sys.Evaluate(target, 20.0, as, r.state.u, r.strokes_m, true, &f);
  }
  Eigen::VectorXd Random(int seed) const {
    std::mt19937 gen(seed);
    std::normal_distribution<double> nd(0.0, 1e-3);
    Eigen::VectorXd z(sys.size());
    for (int k = 0; k < z.size(); ++k) z[k] = nd(gen);
    return z;
  }
};

TEST(CalibReducedPreconditioner, IsTheExactInverseOfJWithoutTheTangentialStrokePull) {
  Fixture fx;
  ASSERT_TRUE(fx.r.report.converged && fx.r.report.released.empty()) << fx.r.report.BriefReport();
  const ActiveSet as = ActiveSet::AllTracking(fx.sys.num_actuators());
  fx.Evaluate(as);
  const CoupledSystem& sys = fx.sys;
  const int n = sys.num_dofs(), m = sys.num_actuators();
  ReducedPreconditioner pre(sys, /*single_precision=*/false);
  ASSERT_TRUE(pre.Factorize());
  // y = M z = J z - sum_i (b_i - (b_i . n_i) n_i) ds_i on node i's rows.
  const Eigen::VectorXd z = fx.Random(1);
  Eigen::VectorXd y;
  sys.Multiply(z, &y);
  double tangential = 0, total = 0;
  for (int i = 0; i < m; ++i) {
    Eigen::Vector3d b, g;
    for (int k = 0; k < 3; ++k) b[k] = Entry(sys, sys.node_dofs(i)[k], n + i), g[k] = Entry(sys, n + i, sys.node_dofs(i)[k]);
    const Eigen::Vector3d nrm = g.normalized();
    const Eigen::Vector3d bt = b - b.dot(nrm) * nrm;
    tangential = std::max(tangential, bt.norm() / b.norm());
    total += bt.norm() / b.norm() / m;
    for (int k = 0; k < 3; ++k) y[sys.node_dofs(i)[k]] -= bt[k] * z[n + i];
  }
  Eigen::VectorXd back;
  pre.Solve(y, &back);
  const double err = (back - z).norm() / z.norm();
  std::printf("tangential part of the stroke pull |b_t| / |b|: mean %.3g, largest %.3g; |M^-1 M z - z| / |z| = %.2e; factor %ld entries\n",
              total, tangential, err, pre.factor_nonzeros());
  EXPECT_LE(err, 1e-8);
  // The down cables run close to the targets' normals (mean 1 %, at most 60 % at a few
  // nodes of this model): what M leaves out, and the preconditioner's own check.
  EXPECT_LT(total, 0.05);
  EXPECT_LT(tangential, std::sqrt(0.75));
}

TEST(CalibReducedPreconditioner, GmresOnTheCoupledJacobianConvergesInAFewIterations) {
  Fixture fx;
  ASSERT_TRUE(fx.r.report.converged) << fx.r.report.BriefReport();
  // Tracking, two nodes at the minimum down tension and one at a stroke limit.
  ActiveSet as = ActiveSet::AllTracking(fx.sys.num_actuators());
  const auto& cfg = fx.m.config();
  as.Change(cfg, 100, NodeStatus::kMinTension);
  as.Change(cfg, 1500, NodeStatus::kMinTension);
  as.Change(cfg, 2000, NodeStatus::kMaxStroke);
  fx.Evaluate(as);
  const CoupledSystem& sys = fx.sys;
  const int n = sys.num_dofs();
  ReducedPreconditioner pre(sys);
  ASSERT_TRUE(pre.Factorize());
  // The eliminated rows hold exactly for M^-1 r: row n+i of J M^-1 r is r_{n+i}.
  const Eigen::VectorXd r = fx.Random(2);
  Eigen::VectorXd z, jz;
  pre.Solve(r, &z);
  sys.Multiply(z, &jz);
  for (const int i : {100, 1500, 2000}) EXPECT_NEAR(jz[n + i], r[n + i], 1e-12 * r.norm()) << i;
  // GMRES on J itself.
  const Eigen::VectorXd x_true = fx.Random(3);
  Eigen::VectorXd b, x;
  sys.Multiply(x_true, &b);
  linalg::Gmres gmres;
  linalg::GmresOptions go;
  go.max_iterations = 30;
  go.relative_tolerance = 1e-10;
  const linalg::GmresSummary s = gmres.Solve([&sys](const Eigen::VectorXd& v, Eigen::VectorXd* w) { sys.Multiply(v, w); },
                                             [&pre](const Eigen::VectorXd& v, Eigen::VectorXd* w) { pre.Solve(v, w); }, b, go, &x);
  Eigen::VectorXd jx;
  sys.Multiply(x, &jx);
  const double residual = (jx - b).norm() / b.norm();
  std::printf("GMRES with the reduced preconditioner: %d iterations, relative residual %.2e (recurrence %.2e)\n", s.iterations, residual,
              s.relative_residual);
  EXPECT_TRUE(s.converged);
  EXPECT_LE(s.iterations, 15);
  EXPECT_LE(residual, 1e-9);
}

TEST(CalibReducedPreconditioner, RefusesAHeldMainCable) {
  Fixture fx;
  ActiveSet as = ActiveSet::AllTracking(fx.sys.num_actuators());
  const fem::Cable& mc = fx.m.structure().cables[fx.m.main_begin()];
  as.Change(fx.m.config(), mc.end_a, NodeStatus::kMaxMainStress, fx.m.main_begin());
  as.Change(fx.m.config(), mc.end_b, NodeStatus::kMaxMainStress, fx.m.main_begin(), true);
  fx.Evaluate(as);
  ReducedPreconditioner pre(fx.sys);
  EXPECT_FALSE(pre.Factorize());
  EXPECT_FALSE(pre.has_factor());
}

}  // namespace
}  // namespace fastcal::calib
