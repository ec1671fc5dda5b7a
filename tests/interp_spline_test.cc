// Natural cubic spline weights in temperature, against an independent
// reference (classic tridiagonal second-derivative algorithm, below).
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "interp/temperature_spline.h"
#include "mesh/temperature_grid.h"

namespace fastcal::interp {
namespace {

// Reference natural spline (e.g. Burden & Faires, Algorithm 3.4): Thomas
// algorithm for the second derivatives, then the textbook evaluation.
double ReferenceSpline(const std::vector<double>& x, const std::vector<double>& y, double t) {
  const int n = static_cast<int>(x.size());
  std::vector<double> h(n - 1), alpha(n, 0.0), l(n, 1.0), mu(n, 0.0), z(n, 0.0), c(n, 0.0), b(n - 1), d(n - 1);
  for (int i = 0; i < n - 1; ++i) h[i] = x[i + 1] - x[i];
  for (int i = 1; i < n - 1; ++i) alpha[i] = 3.0 / h[i] * (y[i + 1] - y[i]) - 3.0 / h[i - 1] * (y[i] - y[i - 1]);
  for (int i = 1; i < n - 1; ++i) {
    l[i] = 2.0 * (x[i + 1] - x[i - 1]) - h[i - 1] * mu[i - 1];
    mu[i] = h[i] / l[i];
    z[i] = (alpha[i] - h[i - 1] * z[i - 1]) / l[i];
  }
  for (int j = n - 2; j >= 0; --j) {
    c[j] = z[j] - mu[j] * c[j + 1];
    b[j] = (y[j + 1] - y[j]) / h[j] - h[j] * (c[j + 1] + 2.0 * c[j]) / 3.0;
    d[j] = (c[j + 1] - c[j]) / (3.0 * h[j]);
  }
  int j = 0;
  while (j < n - 2 && t > x[j + 1]) ++j;
  const double s = t - x[j];
  return y[j] + b[j] * s + c[j] * s * s + d[j] * s * s * s;  // paper eq. 7
}

const std::vector<double> kUniform = mesh::MakeTemperatureGrid();  // −10 … 40
const std::vector<double> kNonUniform = {-12.0, -7.5, -1.0, 0.0, 6.0, 13.5, 20.0, 21.0, 29.0, 41.0};

TEST(InterpSpline, MatchesReferenceOnRandomData) {
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> val(-1.0, 1.0);
  for (const auto* knots : {&kUniform, &kNonUniform}) {
    const NaturalCubicSpline spline(*knots);
    std::uniform_real_distribution<double> temp(knots->front(), knots->back());
    for (int trial = 0; trial < 20; ++trial) {
      std::vector<double> y(knots->size());
      for (double& v : y) v = val(rng);
      for (int i = 0; i < 200; ++i) {
        const double t = temp(rng);
        double s = 0.0;
        ASSERT_EQ(spline.Evaluate(y, t, &s), SplineStatus::kOk);
        EXPECT_NEAR(s, ReferenceSpline(*knots, y, t), 1e-12) << "T = " << t;
      }
    }
  }
}

TEST(InterpSpline, WeightsSumToOneAndAreKroneckerAtKnots) {
  for (const auto* knots : {&kUniform, &kNonUniform}) {
    const NaturalCubicSpline spline(*knots);
    std::vector<double> w;
    for (double t = knots->front(); t <= knots->back(); t += 0.37) {
      ASSERT_EQ(spline.Weights(t, &w), SplineStatus::kOk);
      double sum = 0.0;
      for (double x : w) sum += x;
      EXPECT_NEAR(sum, 1.0, 1e-13);
    }
    for (std::size_t j = 0; j < knots->size(); ++j) {
      ASSERT_EQ(spline.Weights((*knots)[j], &w), SplineStatus::kOk);
      for (std::size_t k = 0; k < w.size(); ++k) EXPECT_NEAR(w[k], j == k ? 1.0 : 0.0, 1e-14);
    }
  }
}

TEST(InterpSpline, ReproducesLinearDataExactly) {
  // A line has zero second derivative: compatible with the natural ends.
  const NaturalCubicSpline spline(kNonUniform);
  std::vector<double> y;
  for (double t : kNonUniform) y.push_back(0.3 - 0.02 * t);
  for (double t = -12.0; t <= 41.0; t += 0.5) {
    double s = 0.0;
    ASSERT_EQ(spline.Evaluate(y, t, &s), SplineStatus::kOk);
    EXPECT_NEAR(s, 0.3 - 0.02 * t, 1e-14);
  }
}

TEST(InterpSpline, ReproducesCubicAwayFromNaturalEnds) {
  // f = ((T − 15)/25)³ on the default grid. The natural ends force
  // s'' = 0 where f'' = ±0.24; that error decays by 2 − √3 ≈ 0.268 per knot
  // toward the middle. Tolerance: in the four middle intervals (5 … 25 °C,
  // ≥ 3 knots from either end) |s − f| ≤ 5e-4 (measured 2.3e-4, i.e.
  // 2.3e-4 of the data range); in the end intervals the error is at least
  // 10× larger (measured 1.2e-2), which shows the ends are what limits it.
  const NaturalCubicSpline spline(kUniform);
  auto f = [](double t) { return std::pow((t - 15.0) / 25.0, 3); };
  std::vector<double> y;
  for (double t : kUniform) y.push_back(f(t));
  double mid = 0.0, end = 0.0;
  for (double t = -10.0; t <= 40.0; t += 0.05) {
    double s = 0.0;
    ASSERT_EQ(spline.Evaluate(y, t, &s), SplineStatus::kOk);
    const double e = std::abs(s - f(t));
    if (t >= 5.0 && t <= 25.0) mid = std::max(mid, e);
    if (t <= -5.0 || t >= 35.0) end = std::max(end, e);
  }
  std::printf("cubic: max error middle %.3g, end intervals %.3g\n", mid, end);
  EXPECT_LT(mid, 5e-4);
  EXPECT_GT(end, 10.0 * mid);
}

TEST(InterpSpline, RefusesTemperaturesOutsideTheGrid) {
  const NaturalCubicSpline spline(kUniform);
  std::vector<double> w = {1.0};
  for (double t : {-10.000001, 40.000001, -100.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    EXPECT_EQ(spline.Weights(t, &w), SplineStatus::kOutOfRange) << t;
    EXPECT_TRUE(w.empty());
    double s = 0.0;
    EXPECT_EQ(spline.Evaluate(std::vector<double>(11, 1.0), t, &s), SplineStatus::kOutOfRange);
    EXPECT_TRUE(std::isnan(s));
  }
  EXPECT_EQ(spline.Weights(-10.0, &w), SplineStatus::kOk);
  EXPECT_EQ(spline.Weights(40.0, &w), SplineStatus::kOk);
  EXPECT_EQ(spline.Interval(40.0), 9);
  EXPECT_EQ(spline.Interval(-10.0), 0);
  EXPECT_EQ(spline.Interval(5.0), 3);  // T_j ≤ T ≤ T_{j+1}, lower interval start
  double s = 0.0;
  EXPECT_EQ(spline.Evaluate(std::vector<double>(10, 1.0), 0.0, &s), SplineStatus::kSizeMismatch);
}

TEST(InterpSpline, BadKnotsThrowWithTheValue) {
  EXPECT_THROW(NaturalCubicSpline({5.0}), std::invalid_argument);
  try {
    NaturalCubicSpline({0.0, 5.0, 5.0});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("[2] = 5"), std::string::npos) << e.what();
  }
  EXPECT_THROW(NaturalCubicSpline({0.0, std::nan(""), 10.0}), std::invalid_argument);
}

TEST(InterpSpline, TwoKnotsIsLinear) {
  const NaturalCubicSpline spline({0.0, 10.0});
  std::vector<double> w;
  ASSERT_EQ(spline.Weights(2.5, &w), SplineStatus::kOk);
  EXPECT_NEAR(w[0], 0.75, 1e-15);
  EXPECT_NEAR(w[1], 0.25, 1e-15);
}

}  // namespace
}  // namespace fastcal::interp
