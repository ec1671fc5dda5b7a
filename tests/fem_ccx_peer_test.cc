// The independent FE cross-check: the FAST model with the ear plates fixed, solved by
// our EquilibriumSolver and by CalculiX (ccx) on the exported SPRINGA deck; every free
// node must agree within 1e-6 m. ccx is required (CI installs calculix-ccx): a missing
// ccx is a failure, not a skip.
#include "fem/ccx/ccx_deck.h"
#include "fem/ccx/ccx_results.h"
#include "fem/equilibrium.h"
#include "models/model_variant.h"
#include "models/reflector_model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

namespace fastcal::fem {
namespace {

namespace fs = std::filesystem;
using models::ReflectorModel;

constexpr double kAgreementM = 1e-6;

std::string CcxPath() {
  const std::string p = FASTCAL_CCX;
  return (p.empty() || p.find("NOTFOUND") != std::string::npos) ? std::string() : p;
}

// A fresh directory under the system temporary directory.
std::string MakeTempDir(const std::string& tag) {
  std::string templ = (fs::temp_directory_path() / ("fastcal_ccx_" + tag + "_XXXXXX")).string();
  if (!mkdtemp(templ.data())) throw std::runtime_error("mkdtemp failed for " + templ);
  return templ;
}

const ReflectorModel& FixedModel() {
  static const ReflectorModel m = [] {
    const std::string dir = MakeTempDir("model");
    const std::string path = dir + "/model_fixed.toml";
    models::WriteModelVariant(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml", models::RingModel::kFixed, path);
    ReflectorModel model = ReflectorModel::Load(path);
    fs::remove_all(dir);
    return model;
  }();
  return m;
}

struct Comparison {
  EquilibriumSummary ours;
  ccx::CcxRunSummary ccx;
  double max_diff_m = 0, median_diff_m = 0, max_anchor_u_m = 0;
  int compared_nodes = 0, ours_slack = 0, ccx_slack = 0;
};

// Solves `target` from the base state with both programs and compares node positions.
Comparison Compare(const ReflectorModel& m, const LoadCase& target, const std::string& tag) {
  Comparison c;
  const Structure& s = m.structure();
  EquilibriumSolver solver(s);
  State ours;
  c.ours = solver.Solve(m.BaseLoadCase(), target, &ours);
  EXPECT_TRUE(c.ours.converged) << c.ours.BriefReport();

  const std::string dir = MakeTempDir(tag);
  {
    std::ofstream deck(dir + "/deck.inp");
    ccx::WriteCcxDeck(s, target, ccx::CcxDeckOptions{}, deck);
  }
  ccx::CcxRunOptions run;
  run.ccx_path = CcxPath();
  run.directory = dir;
  run.threads = 2;
  c.ccx = ccx::RunCcx(run);
  EXPECT_TRUE(c.ccx.ok) << c.ccx.BriefReport() << " (deck kept in " << dir << ")";
  if (!c.ccx.ok) return c;
  const int nn = static_cast<int>(s.nodes.size());
  const ccx::CcxDisplacements d = ccx::ReadCcxDisplacements(c.ccx.dat_path, nn + s.num_anchors);
  const State theirs = ccx::StateFromCcx(s, d);

  std::vector<double> diffs;
  for (int i = 0; i < nn; ++i) {
    if (s.nodes[i].fixed[0] && s.nodes[i].fixed[1] && s.nodes[i].fixed[2]) continue;
    diffs.push_back((ours.Position(s, i) - theirs.Position(s, i)).norm());
  }
  for (int k = 0; k < s.num_anchors; ++k) c.max_anchor_u_m = std::max(c.max_anchor_u_m, d.u_m[nn + k].norm());
  c.compared_nodes = static_cast<int>(diffs.size());
  std::sort(diffs.begin(), diffs.end());
  c.max_diff_m = diffs.back();
  c.median_diff_m = diffs[diffs.size() / 2];
  c.ours_slack = c.ours.slack_cables;
  for (const CableResponse& r : CableResponses(s, target, theirs)) c.ccx_slack += r.slack ? 1 : 0;
  std::printf(
      "[%s] ours: %s\n[%s] %s\n[%s] %d free nodes: max |x_ours - x_ccx| = %.3g m, median %.3g m; "
      "slack cables: ours %d, ccx %d\n",
      tag.c_str(), c.ours.BriefReport().c_str(), tag.c_str(), c.ccx.BriefReport().c_str(), tag.c_str(), c.compared_nodes, c.max_diff_m,
      c.median_diff_m, c.ours_slack, c.ccx_slack);
  if (c.max_diff_m <= kAgreementM)
    fs::remove_all(dir);
  else
    std::printf("[%s] deck and results kept in %s\n", tag.c_str(), dir.c_str());
  return c;
}

// A real CalculiX run on a small tension net (a 3 x 3 grid held by boundary cables to
// anchors in its plane and by down cables, one of them slack, at -10 C, under vertical
// and lateral loads; four cables end up slack): ccx's node positions agree with our
// solver's within kAgreementM (measured 5e-8 m) and both find the same number of slack
// cables. A missing or broken ccx fails here with the reason.
TEST(FemCcxPeer, SmallTensionNetAgreesWithCalculiX) {
  ASSERT_FALSE(CcxPath().empty()) << "CalculiX ccx was not found when configuring (CCX_EXECUTABLE); install "
                                     "calculix-ccx (Debian) and re-run cmake: the FE cross-check needs it";
  Structure s;
  s.reference_temperature_c = 20;
  const double alpha = 1.2e-5;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) {
      Node nd;
      nd.position_m = Vec3(10.0 * i, 10.0 * j, 0.3 * i * j);
      s.nodes.push_back(nd);
    }
  auto id = [](int i, int j) { return 3 * j + i; };
  auto add = [&](int a, int b, const Vec3& xb, double ea, double ratio, CableKind kind) {
    s.cables.push_back({a, b, ea, ratio * (xb - s.nodes[a].position_m).norm(), alpha, kind});
  };
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) {
      if (i < 2) add(id(i, j), id(i + 1, j), s.nodes[id(i + 1, j)].position_m, 1.4e8, 0.995, CableKind::kMain);
      if (j < 2) add(id(i, j), id(i, j + 1), s.nodes[id(i, j + 1)].position_m, 1.4e8, 0.995, CableKind::kMain);
    }
  LoadCase lc;
  lc.temperature_c = -10;
  int anchor = 0;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) {
      const Vec3 x = s.nodes[id(i, j)].position_m;
      // Boundary cables outward from the perimeter nodes, in the net's plane.
      const Vec3 out((i == 0 ? -5.0 : i == 2 ? 5.0 : 0.0), (j == 0 ? -5.0 : j == 2 ? 5.0 : 0.0), 0.0);
      if (out.norm() > 0) {
        lc.anchors_m.push_back(x + out);
        add(id(i, j), AnchorEnd(anchor++), x + out, 2.5e8, 0.99, CableKind::kBoundary);
      }
      // Down cables 3 m below; the centre's is slack (L0 longer than its chord).
      lc.anchors_m.push_back(x + Vec3(0.1 * i, -0.1 * j, -3.0));
      add(id(i, j), AnchorEnd(anchor++), x + Vec3(0.1 * i, -0.1 * j, -3.0), 2e7, (i == 1 && j == 1) ? 1.2 : 0.98, CableKind::kDown);
    }
  s.num_anchors = anchor;
  s.loads_n.assign(s.nodes.size(), Vec3(30.0, -20.0, -500.0));
  s.Finalize();

  EquilibriumSolver solver(s);
  State ours;
  ours.u = Eigen::VectorXd::Zero(s.num_free_dofs());
  const EquilibriumSummary sum = solver.Solve(lc, lc, &ours);
  ASSERT_TRUE(sum.converged) << sum.BriefReport();
  const std::vector<CableResponse> cr = CableResponses(s, lc, ours);
  int slack = 0;
  for (const CableResponse& r : cr) slack += r.slack;
  ASSERT_GT(slack, 0) << "the test wants slack cables";

  const std::string dir = MakeTempDir("small_net");
  {
    std::ofstream deck(dir + "/deck.inp");
    ccx::WriteCcxDeck(s, lc, ccx::CcxDeckOptions{}, deck);
  }
  ccx::CcxRunOptions run;
  run.ccx_path = CcxPath();
  run.directory = dir;
  run.threads = 1;
  const ccx::CcxRunSummary cs = ccx::RunCcx(run);
  ASSERT_TRUE(cs.ok) << cs.BriefReport() << " (deck kept in " << dir << ")";
  const int nn = static_cast<int>(s.nodes.size());
  const ccx::CcxDisplacements d = ccx::ReadCcxDisplacements(cs.dat_path, nn + s.num_anchors);
  const State theirs = ccx::StateFromCcx(s, d);
  double worst = 0, moved = 0;
  for (int i = 0; i < nn; ++i) {
    worst = std::max(worst, (ours.Position(s, i) - theirs.Position(s, i)).norm());
    moved = std::max(moved, (ours.Position(s, i) - s.nodes[i].position_m).norm());
  }
  int ccx_slack = 0;
  for (const CableResponse& r : CableResponses(s, lc, theirs)) ccx_slack += r.slack;
  std::printf(
      "small net: %s; %s; largest displacement %.4f m, max |x_ours - x_ccx| = %.3g m, slack cables: ours %d, "
      "ccx %d\n",
      sum.BriefReport().c_str(), cs.BriefReport().c_str(), moved, worst, slack, ccx_slack);
  EXPECT_GT(moved, 1e-3);  // the loads and the temperature do move the net
  EXPECT_EQ(ccx_slack, slack);
  EXPECT_LE(worst, kAgreementM);  // the criterion of the FAST comparisons below (measured: 5e-8 m)
  fs::remove_all(dir);
}

TEST(FemCcxPeer, BaseStateAtMinus10CAgrees) {
  ASSERT_FALSE(CcxPath().empty()) << "CalculiX ccx not found (install calculix-ccx)";
  const ReflectorModel& m = FixedModel();
  const Comparison c = Compare(m, m.MakeLoadCase(m.base_strokes(), -10.0), "base_m10");
  ASSERT_TRUE(c.ours.converged && c.ccx.ok);
  EXPECT_EQ(c.compared_nodes, m.num_nodes());
  EXPECT_LE(c.max_diff_m, kAgreementM);
  EXPECT_EQ(c.max_anchor_u_m, 0.0);
}

TEST(FemCcxPeer, StrokePatchWithSlackCablesAgrees) {
  ASSERT_FALSE(CcxPath().empty()) << "CalculiX ccx not found (install calculix-ccx)";
  const ReflectorModel& m = FixedModel();
  // A patch of the 400 nodes nearest to a point halfway out on the net; alternating
  // signs by node parity, magnitudes uniform in [0.15, 0.3] m (seeded).
  const int n = m.num_nodes();
  const Vec3 centre = m.geometry().nodes_m[0] + Vec3(60.0, 30.0, 0.0);
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    return (m.geometry().nodes_m[a] - centre).head<2>().norm() < (m.geometry().nodes_m[b] - centre).head<2>().norm();
  });
  std::mt19937 rng(20240611);
  std::uniform_real_distribution<double> magnitude(0.15, 0.3);
  Eigen::VectorXd strokes = m.base_strokes();
  const int patch = 400;
  for (int k = 0; k < patch; ++k) {
    const int i = order[k];
    strokes[i] += (i % 2 == 0 ? 1.0 : -1.0) * magnitude(rng);
  }
  const Comparison c = Compare(m, m.MakeLoadCase(strokes, m.config().reference_temperature_c), "patch");
  ASSERT_TRUE(c.ours.converged && c.ccx.ok);
  EXPECT_GT(c.ours_slack, 0) << "the stroke pattern should make some cables slack";
  EXPECT_GT(c.ccx_slack, 0) << "the stroke pattern should make some cables slack in ccx's solution";
  EXPECT_LE(c.max_diff_m, kAgreementM);
}

}  // namespace
}  // namespace fastcal::fem
