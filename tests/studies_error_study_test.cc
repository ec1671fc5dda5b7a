// The pure parts of the error study's map and convergence modes (no FE): the order
// fit, the apex generators and the warm-start order on the default layout.
#include "geometry/spherical_geometry.h"
#include "interp/triangle_locator.h"
#include "mesh/layout_generator.h"
#include "studies/error_study.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace fastcal::interp {
namespace {

const mesh::Layout& Default() {
  static const mesh::Layout l = mesh::GenerateCapLayout();
  return l;
}

TEST(StudiesErrorStudyOrder, FitOrderRecoversAPowerLaw) {
  const std::vector<double> h = {24.8, 12.4, 6.2, 3.1};
  std::vector<double> e;
  for (double x : h) e.push_back(0.7 * std::pow(x, 2.6));
  EXPECT_NEAR(studies::FitOrder(h, e), 2.6, 1e-12);
  // Zeros are skipped; one usable pair is still an order, none is NaN.
  EXPECT_NEAR(studies::FitOrder({2, 1, 0.5}, {0, 4, 1}), 2.0, 1e-12);
  EXPECT_TRUE(std::isnan(studies::FitOrder({2, 1}, {0, 1})));
}

TEST(StudiesErrorStudyMap, CentroidsOnePerTriangleInsideIt) {
  const auto& l = Default();
  const std::vector<studies::StudyApex> c = studies::TriangleCentroidApexes(l);
  ASSERT_EQ(c.size(), l.triangles.size());
  const TriangleLocator loc(l);
  for (size_t t = 0; t < c.size(); ++t) EXPECT_EQ(loc.Locate(c[t].axis).triangle, static_cast<int>(t)) << c[t].label;
}

TEST(StudiesErrorStudyMap, RandomApexesAreDeterministicAndCoverTheCapEvenly) {
  const auto& l = Default();
  const std::vector<studies::StudyApex> a = studies::RandomLayoutApexes(l, 4000, 7), b = studies::RandomLayoutApexes(l, 4000, 7);
  ASSERT_EQ(a.size(), 4000u);
  int inner = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k].axis, b[k].axis);
    EXPECT_LE(a[k].zenith_deg, 40.0 + 1e-9);
    if (a[k].zenith_deg <= 20.0) ++inner;
  }
  // Uniform in area: P(zenith <= 20) = (1 - cos 20) / (1 - cos 40) = 0.2577; 4000 samples: sd 0.007.
  EXPECT_NEAR(inner / 4000.0, (1 - std::cos(20 * M_PI / 180)) / (1 - std::cos(40 * M_PI / 180)), 0.03);
  EXPECT_THROW(studies::RandomLayoutApexes(l, -1, 1), std::invalid_argument);
}

TEST(StudiesErrorStudyMap, WarmStartOrderVisitsEveryApexWithShortSteps) {
  const auto& l = Default();
  const std::vector<studies::StudyApex> c = studies::TriangleCentroidApexes(l);
  const double edge_deg = 12.44 / 300.4 * 180 / M_PI;
  const std::vector<int> order = studies::WarmStartOrder(c, edge_deg);
  std::vector<int> sorted = order;
  std::sort(sorted.begin(), sorted.end());
  std::vector<int> iota(c.size());
  std::iota(iota.begin(), iota.end(), 0);
  EXPECT_EQ(sorted, iota);
  double sum = 0, worst = 0;
  for (size_t k = 1; k < order.size(); ++k) {
    const double step = geometry::CentralAngle(c[order[k - 1]].axis, c[order[k]].axis) * 180 / M_PI;
    sum += step;
    worst = std::max(worst, step);
  }
  // Neighbouring centroids are about 0.6 edges apart; the sweep steps to a near neighbour.
  EXPECT_LT(sum / (order.size() - 1), 1.0 * edge_deg);
  EXPECT_LT(worst, 3.0 * edge_deg);
  EXPECT_THROW(studies::WarmStartOrder(c, 0.0), std::invalid_argument);
}

TEST(StudiesErrorStudyClasses, ClassErrorsAccumulateAndMerge) {
  studies::ClassErrors a, b;
  a.Add(3e-3, -1e-3);
  a.Add(-4e-3, 1e-3);
  b.Add(0, 2e-3);
  EXPECT_NEAR(a.rms_initial_m(), std::sqrt((9e-6 + 16e-6) / 2), 1e-15);
  EXPECT_EQ(a.max_initial_m, 4e-3);
  a.Merge(b);
  EXPECT_EQ(a.count, 3);
  EXPECT_NEAR(a.rms_improved_m(), std::sqrt(6e-6 / 3), 1e-15);
  EXPECT_EQ(a.max_improved_m, 2e-3);
  studies::EdgeProfile p;
  p.Add(-1e9, 1, 1);  // beyond the ends: the end bins
  p.Add(1e9, 1, 1);
  p.Add(0.05, 1, 1);
  EXPECT_EQ(p.bins.front().count, 1);
  EXPECT_EQ(p.bins.back().count, 1);
  EXPECT_EQ(p.bins[static_cast<size_t>(std::floor((0.05 - p.min_deg) / p.bin_deg))].count, 1);
}

}  // namespace
}  // namespace fastcal::interp
