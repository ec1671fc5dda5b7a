// The assembled residual is the energy gradient and the assembled tangent its
// derivative, on a small structure with cables, anchors, frames and springs.
#include "fem/assembler.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>

namespace fastcal::fem {
namespace {

Structure SmallStructure() {
  Structure s;
  s.nodes.resize(6);
  s.nodes[0].position_m = Vec3(0, 0, 0);
  s.nodes[1].position_m = Vec3(10, 0, 0.5);
  s.nodes[2].position_m = Vec3(5, 8, 0.2);
  // frame nodes 3, 4, 5 around them
  s.nodes[3].position_m = Vec3(-5, -5, 3);
  s.nodes[4].position_m = Vec3(15, -5, 3);
  s.nodes[5].position_m = Vec3(5, 14, 3);
  for (int i = 3; i < 6; ++i) s.nodes[i].has_rotations = true;
  s.nodes[3].fixed[2] = true;
  for (int a = 0; a < 3; ++a)
    for (int b = a + 1; b < 3; ++b)
      s.cables.push_back({a, b, 1.4e8, 0.995 * (s.nodes[b].position_m - s.nodes[a].position_m).norm(), 1.2e-5, CableKind::kMain});
  for (int a = 0; a < 3; ++a) {
    s.cables.push_back({a, 3 + a, 2.5e8, 0.99 * (s.nodes[3 + a].position_m - s.nodes[a].position_m).norm(), 1.2e-5, CableKind::kBoundary});
    s.cables.push_back({a, AnchorEnd(a), 2e7, 2.0, 1.2e-5, CableKind::kDown});
  }
  s.num_anchors = 3;
  for (int k = 0; k < 3; ++k) {
    Beam b;
    b.node_i = 3 + k;
    b.node_j = 3 + (k + 1) % 3;
    b.e_pa = 2e11, b.g_pa = 8e10, b.area_m2 = 0.01, b.i_z_m4 = 1e-3, b.i_y_m4 = 5e-4, b.j_m4 = 2e-4, b.alpha_per_k = 1.2e-5;
    s.beams.push_back(b);
    Spring sp;
    sp.node = 3 + k;
    sp.k_n_per_m = Mat3::Identity() * 1e6;
    s.springs.push_back(sp);
  }
  s.loads_n.assign(6, Vec3(0, 0, -1e3));
  s.Finalize();
  s.initial_forces[4][0] = 50.0;
  return s;
}

LoadCase Case() {
  LoadCase lc;
  lc.temperature_c = -5;
  lc.anchors_m = {Vec3(0, 0, -2.1), Vec3(10, 0, -1.6), Vec3(5, 8, -1.9)};
  return lc;
}

Eigen::VectorXd Apply(const Assembler& a, const std::vector<double>& v, const Eigen::VectorXd& x) {
  Eigen::VectorXd y = Eigen::VectorXd::Zero(x.size());
  for (int j = 0; j < a.num_dofs(); ++j)
    for (int p = a.col_ptr()[j]; p < a.col_ptr()[j + 1]; ++p) {
      const int i = a.row_idx()[p];
      y[i] += v[p] * x[j];
      if (i != j) y[j] += v[p] * x[i];
    }
  return y;
}

// The tangent's prediction of a tiny step h v from u (h = 1e-11 m; the step as represented,
// du = (u + h v) - u, is exact where h v is not): |K(u) du| and the mismatch
// |r(u + du) - r(u) - K(u) du| (max norms, N).
struct StepPrediction {
  double predicted_n = 0, mismatch_n = 0;
};
StepPrediction PredictTinyStep(const Assembler& a, const LoadCase& lc, const Eigen::VectorXd& u, const Eigen::VectorXd& v) {
  Eigen::VectorXd r, rp;
  std::vector<double> k;
  a.Evaluate(lc, u, &r, &k);
  const Eigen::VectorXd up = u + 1e-11 * v, du = up - u;  // [m]
  a.Evaluate(lc, up, &rp, nullptr);
  const Eigen::VectorXd kv = Apply(a, k, du);
  return {kv.lpNorm<Eigen::Infinity>(), (rp - r - kv).lpNorm<Eigen::Infinity>()};
}

TEST(FemAssembler, ResidualIsEnergyGradientAndTangentIsItsDerivative) {
  const Structure s = SmallStructure();
  const Assembler a(s);
  const LoadCase lc = Case();
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0, 1);
  const int n = a.num_dofs();
  Eigen::VectorXd u(n), v(n);
  for (int i = 0; i < n; ++i) u[i] = 1e-3 * g(rng), v[i] = g(rng);
  Eigen::VectorXd r, rp, rm;
  std::vector<double> k;
  a.Evaluate(lc, u, &r, &k);
  const double h = 1e-6;
  const double ep = a.Evaluate(lc, u + h * v, &rp, nullptr);
  const double em = a.Evaluate(lc, u - h * v, &rm, nullptr);
  EXPECT_NEAR((ep - em) / (2 * h), r.dot(v), 1e-6 * r.norm() * v.norm());
  const Eigen::VectorXd kv = Apply(a, k, v);
  EXPECT_LE(((rp - rm) / (2 * h) - kv).norm(), 1e-6 * kv.norm());
}

// The element-form tangent (Evaluate into an ElementTangent, then TangentTimes without
// assembling) is the assembled tangent: the same product to round-off, the same values
// through Assemble, and the derivative of the residual by central differences. One
// down cable is slack (its block must be zero) and every other cable taut.
TEST(FemAssembler, ElementFormTangentProductIsTheAssembledTangentAndTheResidualsDerivative) {
  Structure s = SmallStructure();
  s.cables.back().unstressed_length_m = 2.5;  // node 2's down cable, about 2.1 m long: slack
  const Assembler a(s);
  const LoadCase lc = Case();
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 1);
  const int n = a.num_dofs();
  Eigen::VectorXd u(n);
  for (int i = 0; i < n; ++i) u[i] = 1e-3 * g(rng);
  Eigen::VectorXd r_assembled, r_element;
  std::vector<double> k;
  std::vector<std::uint8_t> slack;
  a.Evaluate(lc, u, &r_assembled, &k, nullptr, &slack);
  Assembler::ElementTangent et;
  a.Evaluate(lc, u, &r_element, &et);
  ASSERT_EQ(slack.back(), 1);
  for (size_t c = 0; c + 1 < slack.size(); ++c) ASSERT_EQ(slack[c], 0) << "cable " << c;
  for (double v : et.cable_k.back()) EXPECT_EQ(v, 0.0);
  EXPECT_EQ((r_element - r_assembled).lpNorm<Eigen::Infinity>(), 0.0);
  // Assemble gives the assembled values (the same sums, possibly in another order).
  std::vector<double> k_element;
  a.Assemble(et, &k_element);
  ASSERT_EQ(k_element.size(), k.size());
  double kmax = 0, kdiff = 0;
  for (size_t p = 0; p < k.size(); ++p) kmax = std::max(kmax, std::abs(k[p])), kdiff = std::max(kdiff, std::abs(k[p] - k_element[p]));
  EXPECT_LE(kdiff, 1e-14 * kmax);
  const double h = 1e-6;
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd v(n);
    for (int i = 0; i < n; ++i) v[i] = g(rng);
    Eigen::VectorXd kv_element, rp, rm;
    a.TangentTimes(et, v, &kv_element);
    ASSERT_EQ(kv_element.size(), n);
    const Eigen::VectorXd kv = Apply(a, k, v);
    EXPECT_LE((kv_element - kv).lpNorm<Eigen::Infinity>(), 1e-13 * kv.lpNorm<Eigen::Infinity>()) << "trial " << trial;
    a.Evaluate(lc, u + h * v, &rp, nullptr);
    a.Evaluate(lc, u - h * v, &rm, nullptr);
    // Central differences: truncation (h^2 times the third derivative) and round-off
    // (eps |R| / h) are both far below 1e-6 of |K v| here.
    EXPECT_LE(((rp - rm) / (2 * h) - kv_element).lpNorm<Eigen::Infinity>(), 1e-6 * kv_element.lpNorm<Eigen::Infinity>())
        << "trial " << trial;
  }
}

// Far from the origin (FAST's nodes are ~300 m out) the residual must still vary
// smoothly at the scale of a Newton step near convergence: chords are formed from
// reference differences, so the round-off is eps |chord|, not eps |x| (which would
// be ~1e-6 N here, the size of the force tolerance).
TEST(FemAssembler, ResidualRoundOffIsAtTheScaleOfTheChordsNotOfThePositions) {
  Structure s = SmallStructure();
  const Vec3 offset(180.3, -211.7, -290.1);
  for (Node& nd : s.nodes) nd.position_m += offset;
  LoadCase lc = Case();
  for (Vec3& a : lc.anchors_m) a += offset;
  const Assembler a(s);
  const int n = a.num_dofs();
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0, 1);
  Eigen::VectorXd u(n), v(n);
  for (int i = 0; i < n; ++i) u[i] = 1e-3 * g(rng), v[i] = g(rng);
  const StepPrediction p = PredictTinyStep(a, lc, u, v);
  EXPECT_LE(p.mismatch_n, 3e-4 * p.predicted_n) << p.predicted_n;
}

// The same for frames: a ring that moves as a whole by centimetres (FAST's ring girder
// under a temperature change) while it deforms by far less. Its forces are formed from
// the deformation, not from K times the whole displacement.
TEST(FemAssembler, FrameRoundOffIsAtTheScaleOfTheDeformationNotOfTheTranslation) {
  Structure s;
  s.nodes.resize(3);
  s.nodes[0].position_m = Vec3(-5, -5, 3);
  s.nodes[1].position_m = Vec3(15, -5, 3);
  s.nodes[2].position_m = Vec3(5, 14, 3);
  for (Node& nd : s.nodes) nd.has_rotations = true;
  for (int k = 0; k < 3; ++k) {
    Beam b;
    b.node_i = k;
    b.node_j = (k + 1) % 3;
    b.e_pa = 2e11, b.g_pa = 8e10, b.area_m2 = 0.3, b.i_z_m4 = 1e-2, b.i_y_m4 = 5e-3, b.j_m4 = 2e-3, b.alpha_per_k = 1.2e-5;
    s.beams.push_back(b);
    Spring sp;
    sp.node = k;
    sp.k_n_per_m = Mat3::Identity() * 5e6;
    s.springs.push_back(sp);
  }
  s.loads_n.assign(3, Vec3(0, 0, -1e3));
  s.Finalize();
  const Assembler a(s);
  LoadCase lc;
  lc.temperature_c = -10;
  const int n = a.num_dofs();
  std::mt19937 rng(9);
  std::normal_distribution<double> g(0, 1);
  Eigen::VectorXd u(n), v(n);
  for (int i = 0; i < n; ++i) u[i] = 1e-5 * g(rng), v[i] = g(rng);
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) u[s.Dof(i, k)] += 0.9 * (k + 1);  // the whole ring moves (metres: plainly)
  const StepPrediction p = PredictTinyStep(a, lc, u, v);
  EXPECT_LE(p.mismatch_n, 1e-6 * p.predicted_n) << p.predicted_n;
}

}  // namespace
}  // namespace fastcal::fem
