// The form-found base state of the bundled FAST model.
#include "fem/equilibrium.h"
#include "models/reflector_model.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>

namespace fastcal::models {
namespace {

const ReflectorModel& Model() {
  static const ReflectorModel m = ReflectorModel::Load(std::string(FASTCAL_SOURCE_DIR) + "/models/fast/model.toml");
  return m;
}

TEST(ModelsBaseState, CountsMatchTheData) {
  const ReflectorModel& m = Model();
  EXPECT_EQ(m.num_nodes(), 2226);
  EXPECT_EQ(m.main_end() - m.main_begin(), 6525);
  EXPECT_EQ(m.num_ear_plates(), 150);
  EXPECT_EQ(m.down_end() - m.down_begin(), 2226);
  EXPECT_EQ(m.structure().beams.size(), 150u);
  EXPECT_EQ(m.structure().springs.size(), 50u);
  std::printf("form-finding: %s\n", m.form_finding_summary().BriefReport().c_str());
}

TEST(ModelsBaseState, ForwardSolveAtT0ReturnsTheSphere) {
  const ReflectorModel& m = Model();
  fem::EquilibriumSolver solver(m.structure());
  fem::State st;
  const fem::LoadCase base = m.BaseLoadCase();
  const auto sum = solver.Solve(base, base, &st);
  ASSERT_TRUE(sum.converged) << sum.BriefReport();
  double worst = 0;
  for (int i = 0; i < m.num_nodes(); ++i) worst = std::max(worst, (st.Position(m.structure(), i) - m.geometry().nodes_m[i]).norm());
  EXPECT_LE(worst, 1e-6);
  std::printf("base state: %s, largest node offset %.3g m\n", sum.BriefReport().c_str(), worst);
  const auto cr = fem::CableResponses(m.structure(), base, st);
  const auto& c = m.config();
  for (int k = m.down_begin(); k < m.down_end(); ++k) {
    EXPECT_GE(cr[k].tension_n, c.down_min_tension_n * (1 - 1e-9));
    EXPECT_LE(cr[k].tension_n, c.down_max_tension_n * (1 + 1e-9));
  }
  for (int k = m.main_begin(); k < m.main_end(); ++k) {
    EXPECT_GE(cr[k].tension_n / c.main_area_m2, c.main_min_stress_pa * (1 - 1e-9));
    EXPECT_LE(cr[k].tension_n / c.main_area_m2, c.main_allowable_stress_pa * (1 + 1e-9));
  }
}

}  // namespace
}  // namespace fastcal::models

namespace fastcal::models {
namespace {

// On the sphere the main cables at a node pull it toward the centre by exactly
// sum N_k a_k / (2R); the down-cable force and the weight balance it radially.
TEST(ModelsBaseState, SphereIdentityHoldsAtEveryInteriorNode) {
  const ReflectorModel& m = Model();
  const auto& s = m.structure();
  const double r = m.config().sphere_radius_m;
  const fem::LoadCase base = m.BaseLoadCase();
  std::vector<double> pull(m.num_nodes(), 0.0);
  std::vector<bool> boundary(m.num_nodes(), false);
  for (int b : m.geometry().boundary_nodes) boundary[b] = true;
  for (int k = m.main_begin(); k < m.main_end(); ++k) {
    const auto& c = s.cables[k];
    const double a = (s.nodes[c.end_b].position_m - s.nodes[c.end_a].position_m).norm();
    pull[c.end_a] += m.base_tensions()[k] * a / (2 * r);
    pull[c.end_b] += m.base_tensions()[k] * a / (2 * r);
  }
  int checked = 0;
  double worst = 0;
  for (int i = 0; i < m.num_nodes(); ++i) {
    if (boundary[i]) continue;
    const fem::Vec3 x = s.nodes[i].position_m;
    const fem::Vec3 outward = x / x.norm();
    const fem::Vec3 down = (base.anchors_m[i] - x).normalized() * m.base_tensions()[m.down_begin() + i];
    const double balance = (down + s.loads_n[i]).dot(outward);
    worst = std::max(worst, std::abs(balance - pull[i]) / pull[i]);
    ++checked;
  }
  EXPECT_EQ(checked, 2226 - 150);
  EXPECT_LE(worst, 1e-9);
  std::printf("sphere identity: largest relative mismatch %.3g over %d interior nodes\n", worst, checked);
}

}  // namespace
}  // namespace fastcal::models
