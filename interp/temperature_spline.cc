#include "interp/temperature_spline.h"

#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include <Eigen/LU>

namespace fastcal::interp {

const char* SplineStatusName(SplineStatus status) {
  switch (status) {
    case SplineStatus::kOk:
      return "ok";
    case SplineStatus::kOutOfRange:
      return "temperature outside the calibrated range";
    case SplineStatus::kSizeMismatch:
      return "data size differs from the number of temperatures";
  }
  return "unknown";
}

NaturalCubicSpline::NaturalCubicSpline(std::vector<double> knots_c) : knots_(std::move(knots_c)) {
  const int n = static_cast<int>(knots_.size());
  std::ostringstream m;
  m.precision(17);
  if (n < 2 || n > kMaxKnots) {
    m << "NaturalCubicSpline: need 2 to " << kMaxKnots << " temperatures, got " << n;
    throw std::invalid_argument(m.str());
  }
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(knots_[i])) {
      m << "NaturalCubicSpline: temperature [" << i << "] is not finite: " << knots_[i];
      throw std::invalid_argument(m.str());
    }
    if (i > 0 && !(knots_[i] > knots_[i - 1])) {
      m << "NaturalCubicSpline: temperatures must be strictly increasing: [" << i - 1 << "] = " << knots_[i - 1] << ", [" << i
        << "] = " << knots_[i];
      throw std::invalid_argument(m.str());
    }
  }
  // Continuity of s' at interior knots (moment equations):
  //   h_{i-1} M_{i-1} + 2(h_{i-1} + h_i) M_i + h_i M_{i+1}
  //     = 6 [(y_{i+1} − y_i)/h_i − (y_i − y_{i-1})/h_{i-1}],
  // with M_0 = M_{N-1} = 0. Written as A M = B y and solved for G = A⁻¹B.
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  Eigen::MatrixXd B = Eigen::MatrixXd::Zero(n, n);
  A(0, 0) = 1.0;
  A(n - 1, n - 1) = 1.0;
  for (int i = 1; i + 1 < n; ++i) {
    const double h0 = knots_[i] - knots_[i - 1], h1 = knots_[i + 1] - knots_[i];
    A(i, i - 1) = h0;
    A(i, i) = 2.0 * (h0 + h1);
    A(i, i + 1) = h1;
    B(i, i - 1) = 6.0 / h0;
    B(i, i) = -6.0 / h0 - 6.0 / h1;
    B(i, i + 1) = 6.0 / h1;
  }
  second_derivative_map_ = A.partialPivLu().solve(B);
}

int NaturalCubicSpline::Interval(double t) const {
  const int n = static_cast<int>(knots_.size());
  if (!(t >= knots_.front() && t <= knots_.back())) return -1;  // also NaN
  int lo = 0, hi = n - 1;                                       // invariant: knots_[lo] <= t, answer in [lo, hi-1]
  while (hi - lo > 1) {
    const int mid = (lo + hi) / 2;
    if (knots_[mid] <= t)
      lo = mid;
    else
      hi = mid;
  }
  return lo;
}

SplineStatus NaturalCubicSpline::Weights(double t, std::vector<double>* w) const {
  w->clear();
  const int j = Interval(t);
  if (j < 0) return SplineStatus::kOutOfRange;
  const int n = static_cast<int>(knots_.size());
  const double h = knots_[j + 1] - knots_[j];
  const double u = (t - knots_[j]) / h;  // in [0, 1]
  const double v = 1.0 - u;
  // s = v y_j + u y_{j+1} + h²/6 [(v³ − v) M_j + (u³ − u) M_{j+1}]
  const double cj = h * h / 6.0 * (v * v * v - v);
  const double cj1 = h * h / 6.0 * (u * u * u - u);
  w->assign(n, 0.0);
  for (int k = 0; k < n; ++k) (*w)[k] = cj * second_derivative_map_(j, k) + cj1 * second_derivative_map_(j + 1, k);
  (*w)[j] += v;
  (*w)[j + 1] += u;
  return SplineStatus::kOk;
}

SplineStatus NaturalCubicSpline::Evaluate(const std::vector<double>& y, double t, double* value) const {
  *value = std::numeric_limits<double>::quiet_NaN();
  if (y.size() != knots_.size()) return SplineStatus::kSizeMismatch;
  std::vector<double> w;
  const SplineStatus s = Weights(t, &w);
  if (s != SplineStatus::kOk) return s;
  double sum = 0.0;
  for (std::size_t k = 0; k < y.size(); ++k) sum += w[k] * y[k];
  *value = sum;
  return s;
}

}  // namespace fastcal::interp
