// The calibration's coupled system (calib/coupled_system.h) on the bundled FAST model:
// its Jacobian against central finite differences of its residual, with every kind of
// condition row in the active set, and its residual at a converged calibration.
#include "calib/calibration.h"
#include "calib/coupled_system.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <random>

namespace fastcal::calib {
namespace {

const models::ReflectorModel& Model() {
  static const models::ReflectorModel m = models::ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  return m;
}

// Column c of the Jacobian (zeros outside the pattern).
Eigen::VectorXd Column(const CoupledSystem& sys, int c) {
  Eigen::VectorXd col = Eigen::VectorXd::Zero(sys.size());
  for (int p = sys.col_ptr()[c]; p < sys.col_ptr()[c + 1]; ++p) col[sys.row_idx()[p]] = sys.values()[p];
  return col;
}

struct Fixture {
  const models::ReflectorModel& m = Model();
  const Paraboloid para{models::ParaboloidOf(m.config()), 120.0, 25.0};
  const TargetSurface to{para, m.geometry().nodes_m};
  const BlendedTarget target{nullptr, &to, 0.7};  // part way from the base sphere
  const double temperature_c = -3.0;
};

// Every kind of row: tracking, both tension limits, both stroke limits, a main cable's
// holder and its follower. About a calibrated state (every down cable taut) the Jacobian is
// the exact derivative of F: central differences with h = 1e-5 m agree to a relative
// 1e-7 of the column (truncation h^2 |F'''| ~ 1e-5 N/m against entries up to 1e7 N/m;
// round-off eps |F| / h ~ 1e-6 N/m).
TEST(CalibCoupledSystem, JacobianMatchesCentralDifferences) {
  Fixture fx;
  const models::ReflectorModel& m = fx.m;
  const auto& cfg = m.config();
  CoupledSystem sys(m, 1e5);
  const int n = sys.num_dofs(), nm = sys.num_actuators();
  ActiveSet as = ActiveSet::AllTracking(nm);
  const fem::Cable& mc = m.structure().cables[m.main_begin() + 100];
  const int holder = mc.end_a, follower = mc.end_b;
  as.Change(cfg, holder, NodeStatus::kMaxMainStress, m.main_begin() + 100, false);
  as.Change(cfg, follower, NodeStatus::kMaxMainStress, m.main_begin() + 100, true);
  const std::vector<std::pair<int, NodeStatus>> limits = {
      {1000, NodeStatus::kMinTension}, {1200, NodeStatus::kMaxTension}, {1400, NodeStatus::kMinStroke}, {1600, NodeStatus::kMaxStroke}};
  for (const auto& [node, st] : limits) {
    ASSERT_NE(node, holder);
    ASSERT_NE(node, follower);
    as.Change(cfg, node, st);
  }

  // About a calibrated state (every down cable taut), perturbed by up to 0.1 mm.
  VirtualCalibrator cal(m);
  const CalibrationResult base = cal.Calibrate(fx.para.axis(), fx.temperature_c);
  ASSERT_TRUE(base.report.converged) << base.report.BriefReport();
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> pm(-1.0, 1.0);  // any sequence will do: not a reference figure
  Eigen::VectorXd u = base.state.u, s = base.strokes_m;
  for (int j = 0; j < n; ++j) u[j] += 1e-4 * pm(rng);
  for (int i = 0; i < nm; ++i) s[i] += 1e-4 * pm(rng);

  Eigen::VectorXd f, fp, fm;
  std::vector<double> tension;
  sys.Evaluate(fx.target, fx.temperature_c, as, u, s, true, &f, &tension);
  ASSERT_EQ(f.size(), n + nm);
  for (int i = 0; i < nm; ++i) ASSERT_GT(tension[i], 0.0) << "down cable " << i << " slack: FD test needs taut cables";
  const CoupledSystem& jac = sys;

  const double h = 1e-5;
  auto fd = [&](const Eigen::VectorXd& du, const Eigen::VectorXd& ds) {
    sys.Evaluate(fx.target, fx.temperature_c, as, u + h * du, s + h * ds, false, &fp);
    sys.Evaluate(fx.target, fx.temperature_c, as, u - h * du, s - h * ds, false, &fm);
    return Eigen::VectorXd((fp - fm) / (2 * h));
  };

  // Columns: the DOFs and strokes of the released nodes and of the main-cable
  // neighbours of the holder and follower, and random ones.
  std::vector<int> cols;
  std::vector<int> nodes = {holder, follower};
  for (const auto& [node, st] : limits) nodes.push_back(node);
  for (int c = m.main_begin(); c < m.main_end(); ++c) {
    const fem::Cable& k = m.structure().cables[c];
    if (k.end_a == holder || k.end_a == follower) nodes.push_back(k.end_b);
    if (k.end_b == holder || k.end_b == follower) nodes.push_back(k.end_a);
  }
  for (const int i : nodes) {
    for (int k = 0; k < 3; ++k) cols.push_back(sys.node_dofs(i)[k]);
    cols.push_back(n + i);
  }
  std::uniform_int_distribution<int> any(0, n + nm - 1);
  for (int k = 0; k < 40; ++k) cols.push_back(any(rng));
  double worst = 0;
  for (const int c : cols) {
    Eigen::VectorXd du = Eigen::VectorXd::Zero(n), ds = Eigen::VectorXd::Zero(nm);
    if (c < n)
      du[c] = 1;
    else
      ds[c - n] = 1;
    const Eigen::VectorXd num = fd(du, ds), col = Column(jac, c);
    const double scale = std::max(col.lpNorm<Eigen::Infinity>(), 1.0);
    const double err = (num - col).lpNorm<Eigen::Infinity>() / scale;
    worst = std::max(worst, err);
    EXPECT_LE(err, 1e-7) << "column " << c << (c < n ? " (displacement)" : " (stroke)") << ": |J| " << scale;
  }
  // Random directions through every unknown: J v by Multiply against F's directional
  // difference.
  for (int trial = 0; trial < 3; ++trial) {
    Eigen::VectorXd v(n + nm);
    for (int j = 0; j < n + nm; ++j) v[j] = pm(rng);
    Eigen::VectorXd jv;
    jac.Multiply(v, &jv);
    const Eigen::VectorXd num = fd(v.head(n), v.tail(nm));
    const double err = (num - jv).lpNorm<Eigen::Infinity>() / jv.lpNorm<Eigen::Infinity>();
    worst = std::max(worst, err);
    EXPECT_LE(err, 1e-7) << "direction " << trial;
  }
  std::printf("%zu columns and 3 directions: largest relative difference %.2e\n", cols.size(), worst);
}

// The system the calibrator solves: at a converged calibration its residual is at the
// calibrator's acceptance (equilibrium 1e-6 N, or stalled at round-off below 1e-3 N;
// shape 1e-7 m; limits 1e-3 N), with the active set it reports.
TEST(CalibCoupledSystem, ResidualVanishesAtACalibration) {
  Fixture fx;
  const models::ReflectorModel& m = fx.m;
  VirtualCalibrator cal(m);
  const CalibrationResult r = cal.Calibrate(fx.para.axis(), fx.temperature_c);
  ASSERT_TRUE(r.report.converged) << r.report.BriefReport();
  CoupledSystem sys(m, cal.options().shape_weight_n_per_m);
  ActiveSet as = ActiveSet::AllTracking(m.num_nodes());
  for (int i = 0; i < m.num_nodes(); ++i)
    if (r.status[i] != NodeStatus::kTracking) as.Change(m.config(), i, r.status[i], r.stress_cable[i], r.stress_follows[i]);
  Eigen::VectorXd f;
  const BlendedTarget full{nullptr, &fx.to, 1.0};
  const CoupledSystem::Norms nm = sys.Evaluate(full, fx.temperature_c, as, r.state.u, r.strokes_m, false, &f);
  EXPECT_LE(nm.eq, 1e-3);  // force_tolerance_n, or a residual stalled at round-off below 1e-3 N
  EXPECT_LE(nm.shape, cal.options().shape_tolerance_m);
  EXPECT_LE(nm.lim, cal.options().limit_tolerance_n);
  std::printf("at %s: equilibrium %.2e N, shape %.2e m, limits %.2e\n", r.report.BriefReport().c_str(), nm.eq, nm.shape, nm.lim);
}

}  // namespace
}  // namespace fastcal::calib
