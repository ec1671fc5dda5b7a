// Newton-Krylov with a kept factor on a prestressed net held by stiff down cables,
// when anchor moves make some down cables slack (the FAST stroke-change case): the
// linear predictor and the factor updates/downdates change the work, not the answer.
#include "fem/equilibrium.h"

#include <gtest/gtest.h>

#include <random>

namespace fastcal::fem {
namespace {

constexpr int kNx = 9, kNy = 8;
constexpr double kSpacing = 10.0, kDownLength = 5.0;

constexpr double kDownTension = 2e3, kDownEa = 2e7;

// A square net (boundary nodes fixed), main cables 1 % short, each interior node
// pulled down by a cable to its own anchor (material stiffness 4e6 N/m against a
// transverse net stiffness of ~1e5 N/m). The reference geometry is the equilibrium
// of the net under the down-cable tensions, so that u = 0 is the base state with
// every down cable taut.
int Id(int i, int j) { return i * kNy + j; }
bool Interior(int i, int j) { return i > 0 && j > 0 && i + 1 < kNx && j + 1 < kNy; }

Structure NetOnly(const std::vector<Vec3>& positions) {
  Structure s;
  s.nodes.resize(kNx * kNy);
  for (int i = 0; i < kNx; ++i)
    for (int j = 0; j < kNy; ++j) {
      Node& n = s.nodes[Id(i, j)];
      n.position_m = positions[Id(i, j)];
      if (!Interior(i, j)) n.fixed[0] = n.fixed[1] = n.fixed[2] = true;
    }
  for (int i = 0; i < kNx; ++i)
    for (int j = 0; j < kNy; ++j) {
      if (i + 1 < kNx) s.cables.push_back({Id(i, j), Id(i + 1, j), 1.4e8, 0.99 * kSpacing, 1.2e-5, CableKind::kMain});
      if (j + 1 < kNy) s.cables.push_back({Id(i, j), Id(i, j + 1), 1.4e8, 0.99 * kSpacing, 1.2e-5, CableKind::kMain});
    }
  s.loads_n.assign(s.nodes.size(), Vec3::Zero());
  return s;
}

Structure Net() {
  std::vector<Vec3> flat(kNx * kNy);
  for (int i = 0; i < kNx; ++i)
    for (int j = 0; j < kNy; ++j) flat[Id(i, j)] = Vec3(kSpacing * i, kSpacing * j, 0);
  // Stage 1: the net under the down-cable tensions as dead loads (a small initial
  // sag gives the flat net its transverse stiffness).
  Structure pre = NetOnly(flat);
  for (int i = 0; i < kNx; ++i)
    for (int j = 0; j < kNy; ++j)
      if (Interior(i, j)) pre.loads_n[Id(i, j)] = Vec3(0, 0, -kDownTension);
  pre.Finalize();
  State st;
  st.u = Eigen::VectorXd::Zero(pre.num_free_dofs());
  for (int i = 0; i < kNx; ++i)
    for (int j = 0; j < kNy; ++j)
      if (Interior(i, j)) st.u[pre.Dof(Id(i, j), 2)] = -0.05;
  LoadCase none;
  EquilibriumSolver solver(pre);
  const EquilibriumSummary sum = solver.Solve(none, none, &st);
  EXPECT_TRUE(sum.converged) << sum.BriefReport();
  std::vector<Vec3> sagged(kNx * kNy);
  for (int k = 0; k < kNx * kNy; ++k) sagged[k] = st.Position(pre, k);
  // Stage 2: the sagged net held by taut down cables of that tension.
  Structure s = NetOnly(sagged);
  int anchors = 0;
  for (int i = 0; i < kNx; ++i)
    for (int j = 0; j < kNy; ++j)
      if (Interior(i, j))
        s.cables.push_back({Id(i, j), AnchorEnd(anchors++), kDownEa, kDownLength / (1 + kDownTension / kDownEa), 1.2e-5, CableKind::kDown});
  s.num_anchors = anchors;
  s.Finalize();
  return s;
}

LoadCase BaseCase(const Structure& s) {
  LoadCase lc;
  for (const Cable& c : s.cables)
    if (IsAnchorEnd(c.end_b)) lc.anchors_m.push_back(s.nodes[c.end_a].position_m - Vec3(0, 0, kDownLength));
  return lc;
}

struct Outcome {
  EquilibriumSummary summary;
  State state;
};

Outcome SolveFromBase(const Structure& s, const State& base, const LoadCase& base_lc, const LoadCase& target, const EquilibriumOptions& opt,
                      bool warm) {
  EquilibriumSolver solver(s, opt);
  Outcome r;
  r.state = base;
  if (warm) {
    EXPECT_TRUE(solver.Prepare(base_lc, base));
  }
  r.summary = solver.Solve(base_lc, target, &r.state);
  return r;
}

TEST(FemEquilibriumSlack, PredictorAndFactorUpdatesAgreeWithPlainNewton) {
  const Structure s = Net();
  const LoadCase base_lc = BaseCase(s);
  State base;
  {
    EquilibriumSolver solver(s);
    const EquilibriumSummary sum = solver.Solve(base_lc, base_lc, &base);
    ASSERT_TRUE(sum.converged) << sum.BriefReport();
    ASSERT_EQ(sum.slack_cables, 0);
    ASSERT_LT(sum.initial_residual_n, 1e-3);  // u = 0 is the base state
  }
  // Anchors moved by U(-0.3, 0.3) m along z: the raised ones go slack.
  LoadCase target = base_lc;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> dz(-0.3, 0.3);
  for (Vec3& a : target.anchors_m) a.z() += dz(rng);

  EquilibriumOptions plain;
  plain.reuse_factorization = false;
  plain.linear_predictor = false;
  plain.modify_factor = false;
  const Outcome ref = SolveFromBase(s, base, base_lc, target, plain, false);
  ASSERT_TRUE(ref.summary.converged) << ref.summary.BriefReport();
  ASSERT_GT(ref.summary.slack_cables, 3);

  for (const bool warm : {true, false})
    for (const bool predictor : {true, false})
      for (const bool modify : {true, false}) {
        EquilibriumOptions opt;
        opt.linear_predictor = predictor;
        opt.modify_factor = modify;
        const Outcome r = SolveFromBase(s, base, base_lc, target, opt, warm);
        SCOPED_TRACE(::testing::Message() << "warm " << warm << " predictor " << predictor << " modify " << modify);
        ASSERT_TRUE(r.summary.converged) << r.summary.BriefReport();
        EXPECT_EQ(r.summary.slack_cables, ref.summary.slack_cables);
        EXPECT_LT((r.state.u - ref.state.u).lpNorm<Eigen::Infinity>(), 1e-9);
        EXPECT_LE(r.summary.final_residual_n, 1e-6);
        if (modify && warm) {
          EXPECT_GT(r.summary.factor_modifications, 0);
        }
        if (!modify) {
          EXPECT_EQ(r.summary.factor_modifications, 0);
        }
        EXPECT_EQ(r.summary.predictor_used, predictor);
        if (warm && modify) {
          EXPECT_EQ(r.summary.factorizations, 0) << r.summary.BriefReport();
        }
      }
}

// DropFactor (issue 16: a warm-started build's chain resets its verification solver so):
// after solves that leave a factor with slack cables modified in and out, and a Prepare,
// a solve after DropFactor gives what a new solver gives, bit for bit, with the same work.
TEST(FemEquilibriumSlack, ASolveAfterDropFactorIsAFreshSolversBitForBit) {
  const Structure s = Net();
  const LoadCase base_lc = BaseCase(s);
  LoadCase other = base_lc, target = base_lc;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> dz(-0.3, 0.3);
  for (Vec3& a : other.anchors_m) a.z() += dz(rng);
  for (Vec3& a : target.anchors_m) a.z() += dz(rng);
  // The start of the solve compared: the equilibrium under `other` (some cables slack).
  State start;
  EquilibriumSolver used(s);
  ASSERT_TRUE(used.Solve(base_lc, other, &start).converged);
  ASSERT_GT(used.Solve(base_lc, other, &start).slack_cables, 0);
  State scratch;
  ASSERT_TRUE(used.Solve(base_lc, target, &scratch).converged);
  ASSERT_TRUE(used.Prepare(base_lc, State{}));
  used.DropFactor();
  State a = start, b = start;
  const EquilibriumSummary sa = used.Solve(target, target, &a);
  EquilibriumSolver fresh(s);
  const EquilibriumSummary sb = fresh.Solve(target, target, &b);
  ASSERT_TRUE(sa.converged) << sa.BriefReport();
  ASSERT_TRUE(sb.converged) << sb.BriefReport();
  EXPECT_EQ(a.u.size(), b.u.size());
  EXPECT_TRUE((a.u.array() == b.u.array()).all()) << "largest difference " << (a.u - b.u).lpNorm<Eigen::Infinity>() << " m";
  EXPECT_EQ(sa.iterations, sb.iterations);
  EXPECT_EQ(sa.factorizations, sb.factorizations);
  EXPECT_EQ(sa.factorizations, 1);
  EXPECT_EQ(sa.cg_iterations, sb.cg_iterations);
  EXPECT_EQ(sa.factor_modifications, sb.factor_modifications);
  // Without DropFactor the kept factor is used (no factorisation): the history matters.
  State c = start;
  const EquilibriumSummary sc = used.Solve(target, target, &c);
  EXPECT_EQ(sc.factorizations, 0) << sc.BriefReport();
}

TEST(FemEquilibriumSlack, OptionsCheckNamesTheViolation) {
  std::string why;
  EquilibriumOptions o;
  EXPECT_TRUE(o.Check(&why));
  o.max_factor_modifications = -1;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("max_factor_modifications"), std::string::npos);
  o = EquilibriumOptions{};
  o.predictor_step = 0;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("predictor_step"), std::string::npos);
  o = EquilibriumOptions{};
  o.cg_relative_tolerance = 2;
  EXPECT_FALSE(o.Check(&why));
  o = EquilibriumOptions{};
  o.cg_loosest_relative_tolerance = 1e-9;  // tighter than cg_relative_tolerance
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("cg_loosest_relative_tolerance"), std::string::npos);
  o = EquilibriumOptions{};
  o.cholesky.ordering = static_cast<linalg::SparseCholeskyOptions::Ordering>(-1);
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("cholesky"), std::string::npos);
}

}  // namespace
}  // namespace fastcal::fem
