// Closed-form equilibrium cases (docs/conventions.md §12).
#include "fem/equilibrium.h"

#include <gtest/gtest.h>

#include <cmath>

namespace fastcal::fem {
namespace {

struct TwoLinkCase {
  double l, ea, t0, p, l0, w, t;
};

// Two collinear cables of projected length L between fixed ends, transverse load P
// at the middle node.
TEST(FemEquilibrium, TwoLinkTableToOneMicroRelative) {
  const TwoLinkCase cases[] = {{11, 1.365e8, 1.0e5, 5.0e3, 10.991947291, 0.217212, 126629},
                               {11, 1.365e8, 1.0e5, 5.0e4, 10.991947291, 0.712888, 386564},
                               {11, 1.365e8, 0, 5.0e3, 11.0, 0.365419, 75297.5},
                               {10, 1.0e6, 1.0e3, 1.0e3, 9.990009990, 0.935329, 5369.0}};
  for (const auto& c : cases) {
    Structure s;
    s.nodes.resize(3);
    s.nodes[0].position_m = Vec3(-c.l, 0, 0);
    s.nodes[1].position_m = Vec3(0, 0, 0);
    s.nodes[2].position_m = Vec3(c.l, 0, 0);
    for (int k = 0; k < 3; ++k) s.nodes[0].fixed[k] = s.nodes[2].fixed[k] = true;
    s.nodes[1].fixed[1] = true;  // planar problem
    const double l0 = c.l / (1 + c.t0 / c.ea);
    EXPECT_NEAR(l0, c.l0, 1e-9);
    s.cables.push_back({0, 1, c.ea, l0, 0.0, CableKind::kMain});
    s.cables.push_back({1, 2, c.ea, l0, 0.0, CableKind::kMain});
    s.loads_n.assign(3, Vec3::Zero());
    s.loads_n[1] = Vec3(0, 0, -c.p);
    s.Finalize();
    EquilibriumOptions opt;
    opt.force_tolerance_n = 1e-9 * c.p;
    EquilibriumSolver solver(s, opt);
    State st;
    // A slack straight net has no transverse stiffness: start from a small sag.
    st.u = Eigen::VectorXd::Zero(s.num_free_dofs());
    st.u[s.Dof(1, 2)] = -0.01 * c.l;
    LoadCase lc;
    const EquilibriumSummary sum = solver.Solve(lc, lc, &st);
    ASSERT_TRUE(sum.converged) << sum.BriefReport();
    const double w = -st.u[s.Dof(1, 2)];
    // Exact: P = 2 EA (sqrt(L^2 + w^2) - L0) / L0 * w / sqrt(L^2 + w^2).
    const double len = std::hypot(c.l, w);
    const double p_exact = 2 * c.ea * (len - l0) / l0 * w / len;
    EXPECT_NEAR(p_exact, c.p, 1e-9 * c.p);
    // Independent root of the closed form by bisection on w in (0, L).
    double lo = 0, hi = c.l;
    for (int k = 0; k < 200; ++k) {
      const double mid = 0.5 * (lo + hi), lm = std::hypot(c.l, mid);
      const double pm = 2 * c.ea * std::max(0.0, lm - l0) / l0 * mid / lm;
      (pm < c.p ? lo : hi) = mid;
    }
    EXPECT_NEAR(w, 0.5 * (lo + hi), 1e-6 * c.w) << "P = " << c.p;
    // The table prints w to 6 decimals: agree within half a unit of the last digit.
    EXPECT_NEAR(w, c.w, 0.5e-6 + 1e-12) << "P = " << c.p;
    const double t = c.ea * (len - l0) / l0;
    EXPECT_NEAR(t, c.t, 1e-5 * c.t);
  }
}

TEST(FemEquilibrium, ThermalBarGainsEAlphaDeltaT) {
  // A fixed-fixed cable, taut at T0 with a small prestress, cooled by 30 K, in a chain
  // of three so that the middle nodes are free along the axis.
  Structure s;
  s.nodes.resize(4);
  for (int i = 0; i < 4; ++i) {
    s.nodes[i].position_m = Vec3(10.0 * i, 0, 0);
    s.nodes[i].fixed[1] = s.nodes[i].fixed[2] = true;
  }
  s.nodes[0].fixed[0] = s.nodes[3].fixed[0] = true;
  const double e = 1.95e11, a = 7e-4, alpha = 1.2e-5, sigma0 = 1e6;
  for (int i = 0; i < 3; ++i) s.cables.push_back({i, i + 1, e * a, 10.0 / (1 + sigma0 / e), alpha, CableKind::kMain});
  s.reference_temperature_c = 20;
  s.Finalize();
  EquilibriumSolver solver(s);
  State st;
  LoadCase from, to;
  from.temperature_c = 20;
  to.temperature_c = -10;
  const EquilibriumSummary sum = solver.Solve(from, to, &st);
  ASSERT_TRUE(sum.converged) << sum.BriefReport();
  const auto r = CableResponses(s, to, st);
  // Engineering-strain law: sigma = E (L - L0') / L0' with L0' = L0 (1 + alpha dT).
  const double l0 = 10.0 / (1 + sigma0 / e), l0t = l0 * (1 + alpha * -30);
  const double sigma = e * (10.0 - l0t) / l0t;
  for (const auto& c : r) EXPECT_NEAR(c.tension_n / a, sigma, 1e-6 * sigma);
  // ... which is sigma0 + E alpha |dT| to first order (23.4 MPa for 30 K at 1.95e11 * 1.2e-5... per K 2.34 MPa).
  EXPECT_NEAR(sigma - sigma0, e * alpha * 30, 0.01 * e * alpha * 30);
}

TEST(FemEquilibrium, FailsCleanlyOnAnUnsupportedNode) {
  // A free node held by one slack cable only: singular; the solver must report, not hang.
  Structure s;
  s.nodes.resize(2);
  s.nodes[1].position_m = Vec3(1, 0, 0);
  for (int k = 0; k < 3; ++k) s.nodes[0].fixed[k] = true;
  s.cables.push_back({0, 1, 1e6, 2.0, 0.0, CableKind::kMain});
  s.loads_n.assign(2, Vec3::Zero());
  s.loads_n[1] = Vec3(0, 1e3, 0);
  s.Finalize();
  EquilibriumOptions opt;
  opt.max_iterations = 10;
  opt.max_step_halvings = 2;
  EquilibriumSolver solver(s, opt);
  State st;
  LoadCase lc;
  const EquilibriumSummary sum = solver.Solve(lc, lc, &st);
  EXPECT_FALSE(sum.converged);
  EXPECT_FALSE(sum.message.empty());
  EXPECT_LT(sum.time_s, 5.0);
}

}  // namespace
}  // namespace fastcal::fem
