// The error study's aggregations, observed orders and tables on synthetic results
// (no FE): closed-form orders and hand-summed classes.
#include "studies/error_study_tables.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <sstream>

namespace fastcal::studies {
namespace {

int Fields(const std::string& line) { return static_cast<int>(std::count(line.begin(), line.end(), ',')) + 1; }

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> v;
  std::stringstream ss(text);
  for (std::string l; std::getline(ss, l);) v.push_back(l);
  return v;
}

// A level whose class c has `n` actuators with error e_c(h) each, for the three methods
// (initial = 2 x improved = 4 x edge model); `total` actuators in all.
LevelClassTotals SyntheticLevel(double h) {
  LevelClassTotals t;
  t.apexes = 7;
  // class 0: RMS ~ h^2, max ~ h; class 1: RMS ~ h^1.5; all the others empty.
  for (int k = 0; k < 10; ++k) t.classes[0].Add(2 * 0.3 * h * h, 0.3 * h * h, 0.15 * h * h);
  t.classes[0].max_initial_m = 2 * h;
  t.classes[0].max_improved_m = h;
  t.classes[0].max_edge_m = 0.5 * h;
  for (int k = 0; k < 5; ++k) t.classes[1].Add(std::pow(h, 1.5), 0.5 * std::pow(h, 1.5), 0.25 * std::pow(h, 1.5));
  t.classes[kNumActuatorClasses].Merge(t.classes[0]);
  t.classes[kNumActuatorClasses].Merge(t.classes[1]);
  t.total_actuators = 15;
  return t;
}

TEST(StudiesErrorStudyTables, ObservedOrdersOfClosedFormErrors) {
  const std::vector<double> h = {0.04, 0.02, 0.01};
  const std::vector<LevelClassTotals> totals = {SyntheticLevel(h[0]), SyntheticLevel(h[1]), SyntheticLevel(h[2])};
  const std::vector<ObservedOrder> orders = ObservedOrders(h, totals);
  ASSERT_EQ(orders.size(), static_cast<size_t>((kNumActuatorClasses + 1) * 3 * 3));  // classes + all, 3 methods, 3 quantities
  auto find = [&](int c, const std::string& q, const std::string& m) {
    for (const auto& o : orders)
      if (o.class_index == c && o.quantity == q && o.method == m) return o;
    ADD_FAILURE() << "no order " << c << " " << q << " " << m;
    return ObservedOrder{};
  };
  const double tol = 1e-10;
  for (const char* m : {"initial", "improved", "edge-model"}) {
    const ObservedOrder rms0 = find(0, "rms", m);
    EXPECT_NEAR(rms0.order_fit, 2.0, tol);
    ASSERT_EQ(rms0.orders_pairwise.size(), 2u);
    for (double p : rms0.orders_pairwise) EXPECT_NEAR(p, 2.0, tol);
    EXPECT_NEAR(find(0, "contribution", m).order_fit, 2.0, tol);  // fixed total: same order as the sum of squares
    EXPECT_NEAR(find(0, "max", m).order_fit, 1.0, tol);
    EXPECT_NEAR(find(1, "rms", m).order_fit, 1.5, tol);
    // An empty class has e = 0 at every level: no pairs to fit.
    EXPECT_TRUE(std::isnan(find(2, "rms", m).order_fit));
  }
  // The nesting: class, then method (initial, improved), then quantity (rms, contribution, max).
  EXPECT_EQ(orders[0].method, "initial");
  EXPECT_EQ(orders[0].quantity, "rms");
  EXPECT_EQ(orders[4].quantity, "contribution");
  EXPECT_EQ(orders[4].method, "improved");
  EXPECT_EQ(orders.back().class_index, kNumActuatorClasses);
  EXPECT_EQ(PairwiseOrdersText({2.0, 1.996}), "2.00;2.00");
  const std::string csv = ConvergenceOrdersTable(orders).Text();
  EXPECT_EQ(Lines(csv)[0], "class,quantity,method,order_fit,orders_pairwise");
  EXPECT_EQ(Lines(csv)[1], "inside_far,rms,initial,2.0000,2.00;2.00");
}

MapRow Row(int index, bool converged, double initial_m, double improved_m) {
  MapRow r;
  r.index = index;
  r.apex.label = "t" + std::to_string(index);
  r.converged = converged;
  r.truth_time_s = 1.25;
  if (converged) {
    r.detail.errors.rms_initial_m = initial_m;
    r.detail.errors.rms_improved_m = improved_m;
    r.detail.by_class[0].Add(initial_m, improved_m);
    r.detail.by_class[2].Add(2 * initial_m, 2 * improved_m);
    r.detail.by_class[2].Add(0, 0);
  }
  return r;
}

TEST(StudiesErrorStudyTables, AggregatesConvergedMapRowsByClass) {
  const std::vector<MapRow> rows = {Row(0, true, 1e-3, 1e-4), Row(1, false, 0, 0), Row(2, true, 2e-3, 6e-4), Row(3, true, 1e-3, 3e-4)};
  const MapClassTotals t = AggregateMapByClass(rows);
  EXPECT_EQ(t.converged_rows, 3);
  EXPECT_EQ(t.by_class[0].count, 3);
  EXPECT_EQ(t.by_class[2].count, 6);
  EXPECT_EQ(t.by_class[1].count, 0);
  EXPECT_EQ(t.all.count, 9);
  EXPECT_NEAR(t.by_class[0].sumsq_initial_m2, 1e-6 + 4e-6 + 1e-6, 1e-18);
  EXPECT_NEAR(t.by_class[2].sumsq_improved_m2, 4 * (1e-8 + 36e-8 + 9e-8), 1e-18);
  EXPECT_DOUBLE_EQ(t.by_class[2].max_initial_m, 4e-3);
  EXPECT_NEAR(t.all.sumsq_initial_m2, t.by_class[0].sumsq_initial_m2 + t.by_class[2].sumsq_initial_m2, 1e-18);
  ASSERT_EQ(t.ratios.size(), 3u);  // sorted: 0.1, 0.3, 0.3
  EXPECT_NEAR(t.ratios.front(), 0.1, 1e-12);
  EXPECT_NEAR(t.median_ratio(), 0.3, 1e-12);
  EXPECT_TRUE(std::isnan(AggregateMapByClass({Row(0, false, 0, 0)}).median_ratio()));

  const std::vector<std::string> cls = Lines(MapClassesTable(t).Text());
  ASSERT_EQ(cls.size(), static_cast<size_t>(1 + kNumActuatorClasses + 1));
  EXPECT_EQ(cls[0],
            "class,actuators_per_apex,rms_initial_mm,rms_improved_mm,max_initial_mm,max_improved_mm,share_sumsq_initial,"
            "share_sumsq_improved,rms_edge_mm,max_edge_mm,share_sumsq_edge");
  EXPECT_EQ(cls[2], "inside_near,0.000,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000");
  EXPECT_EQ(cls.back().substr(0, 10), "all,3.000,");
  EXPECT_NE(cls.back().find(",1,1,"), std::string::npos) << cls.back();  // the shares of "all": 1 for every method
  EXPECT_EQ(cls.back().substr(cls.back().size() - 2), ",1");
}

TEST(StudiesErrorStudyTables, MapTableHasEveryColumnInEveryRow) {
  ErrorMapResult res;
  res.rows = {Row(0, true, 1e-3, 1e-4), Row(1, false, 0, 0)};
  const std::vector<std::string> lines = Lines(MapTable(res).Text());
  ASSERT_EQ(lines.size(), 3u);
  // 11 apex columns + 4 of the edge model's; 7 totals; per class n, rms and max of the
  // initial and improved methods and rms and max of the edge model; 8 + 4 worst-actuator
  // columns (improved, edge model); the FE time and x, y, z.
  const int columns = 11 + 4 + 7 + 7 * kNumActuatorClasses + 8 + 4 + 4;
  EXPECT_EQ(Fields(lines[0]), columns);
  EXPECT_EQ(Fields(lines[1]), columns);
  EXPECT_EQ(Fields(lines[2]), columns);  // a failed FE truth: the error cells empty, not missing
  EXPECT_EQ(lines[0].rfind("order,chain,label,azimuth_deg,zenith_deg,triangle,converged,", 0), 0u) << lines[0];
  EXPECT_NE(lines[0].find(",n_inside_far,rms_initial_inside_far_mm,rms_improved_inside_far_mm,max_initial_inside_far_mm,"
                          "max_improved_inside_far_mm,rms_edge_inside_far_mm,max_edge_inside_far_mm,n_inside_near,"),
            std::string::npos);
  EXPECT_EQ(lines[0].substr(lines[0].size() - 19), ",truth_time_s,x,y,z");
  // Converged: mm with 6 decimals, the ratio with 6, the FE time with 4.
  EXPECT_NE(lines[1].find(",1.000000,0.100000,"), std::string::npos) << lines[1];
  EXPECT_NE(lines[1].find(",1.2500,"), std::string::npos) << lines[1];
  EXPECT_NE(lines[2].find(",1.25,"), std::string::npos) << lines[2];
  EXPECT_NE(lines[2].find(",,,,"), std::string::npos) << lines[2];
}

TEST(StudiesErrorStudyTables, LevelTotalsAndSummary) {
  ErrorMapResult r;
  r.rows = {Row(0, true, 1e-3, 1e-4), Row(1, true, 3e-3, 2e-4)};
  const LevelClassTotals t = AggregateLevelByClass(r);
  EXPECT_EQ(t.apexes, 2);
  EXPECT_EQ(t.total_actuators, 6);
  EXPECT_EQ(t.classes[kNumActuatorClasses].count, 6);
  EXPECT_NEAR(t.Rms(0, false), std::sqrt((1e-6 + 9e-6) / 2), 1e-15);
  EXPECT_NEAR(t.Contribution(0, true), std::sqrt((1e-8 + 4e-8) / 6), 1e-15);
  EXPECT_DOUBLE_EQ(t.Max(2, false), 6e-3);
  ConvergenceLevel lv;
  lv.edge_nominal_m = 12.4;
  lv.edge_mean_m = 12.123456789;
  lv.result = r;
  const std::vector<std::string> sum = Lines(ConvergenceSummaryTable({lv}, {t}).Text());
  ASSERT_EQ(sum.size(), static_cast<size_t>(1 + kNumActuatorClasses + 1));
  EXPECT_EQ(sum[1].rfind("12.4,12.123457,inside_far,1.000,2.236068,", 0), 0u) << sum[1];
  const std::vector<std::string> rows = Lines(ConvergenceTable({lv}).Text());
  EXPECT_EQ(rows.size(), static_cast<size_t>(1 + 2 * (kNumActuatorClasses + 1)));
  EXPECT_EQ(Fields(rows[0]), 14);  // 12 + rms and max of the edge model
}

TEST(StudiesErrorStudySetUp, KnotMidpointsAroundATemperature) {
  const std::vector<double> knots = {5, 10, 15};
  EXPECT_EQ(KnotMidpointsAround(knots, 10), (std::vector<double>{7.5, 12.5}));  // a knot: both neighbours
  EXPECT_EQ(KnotMidpointsAround(knots, 11), (std::vector<double>{12.5}));       // inside one interval
  EXPECT_EQ(KnotMidpointsAround(knots, 5), (std::vector<double>{7.5}));         // the first knot
  EXPECT_TRUE(KnotMidpointsAround({10}, 10).empty());                           // one knot: no interval
  EXPECT_TRUE(KnotMidpointsAround(knots, 30).empty());
}

TEST(StudiesErrorStudySetUp, EvenlyThinnedKeepsEveryKthInOrder) {
  std::vector<StudyApex> v(10);
  for (int k = 0; k < 10; ++k) v[static_cast<size_t>(k)].label = std::to_string(k);
  auto labels = [](const std::vector<StudyApex>& a) {
    std::string s;
    for (const auto& x : a) s += x.label;
    return s;
  };
  EXPECT_EQ(labels(EvenlyThinned(v, 3)), "036");  // k * 10 / 3 = 0, 3, 6
  EXPECT_EQ(labels(EvenlyThinned(v, 5)), "02468");
  EXPECT_EQ(labels(EvenlyThinned(v, 0)), "0123456789");
  EXPECT_EQ(labels(EvenlyThinned(v, 20)), "0123456789");
}

}  // namespace
}  // namespace fastcal::studies
