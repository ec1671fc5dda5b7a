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
  std::printf("[%s] ours: %s\n[%s] %s\n[%s] %d free nodes: max |x_ours - x_ccx| = %.3g m, median %.3g m; "
              "slack cables: ours %d, ccx %d\n",
              tag.c_str(), c.ours.BriefReport().c_str(), tag.c_str(), c.ccx.BriefReport().c_str(), tag.c_str(),
              c.compared_nodes, c.max_diff_m, c.median_diff_m, c.ours_slack, c.ccx_slack);
  if (c.max_diff_m <= kAgreementM) fs::remove_all(dir);
  else std::printf("[%s] deck and results kept in %s\n", tag.c_str(), dir.c_str());
  return c;
}

TEST(FemCcxPeer, CcxIsInstalled) {
  ASSERT_FALSE(CcxPath().empty()) << "CalculiX ccx was not found when configuring (CCX_EXECUTABLE); install "
                                     "calculix-ccx (Debian) and re-run cmake: the FE cross-check needs it";
  ASSERT_TRUE(fs::exists(CcxPath())) << "ccx configured as " << CcxPath() << " does not exist";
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
