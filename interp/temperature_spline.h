// Natural cubic spline in temperature (paper eq. 7–11), as linear weights.
//
// For knots T_1 < … < T_N (uniform or NOT: any strictly increasing finite
// knots) the natural cubic spline through data y_j (second derivative 0 at
// both ends, paper eq. 10: c_1 = c_N = 0) is linear in the data:
//     s(T) = Σ_j w_j(T) y_j.
// The weights depend only on T and the knots, so they are computed once per
// query temperature and applied to all 2226 strokes at once (docs/interpolation.md).
// Eq. 11: on T_j ≤ T ≤ T_{j+1} the spline is the cubic of interval j.
// Outside [T_1, T_N] there is no data: the query is refused (status
// kOutOfRange), never extrapolated.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace fastcal::interp {

enum class SplineStatus {
  kOk,
  kOutOfRange,    // T outside [T_1, T_N] or not finite
  kSizeMismatch,  // data vector length differs from the number of knots
};

// "ok", "temperature outside the calibrated range", …
const char* SplineStatusName(SplineStatus status);

class NaturalCubicSpline {
 public:
  // Knots in °C, at least 2 and at most kMaxKnots, finite, strictly
  // increasing. Throws std::invalid_argument naming the offending index and
  // value. Keeps an N × N map (8 N² bytes).
  static constexpr int kMaxKnots = 2000;
  explicit NaturalCubicSpline(std::vector<double> knots_c);

  // Weights w (resized to N) with s(T) = Σ w_j y_j; they sum to 1 and
  // w = e_j at T = T_j. On kOutOfRange `w` is left empty.
  SplineStatus Weights(double temperature_c, std::vector<double>* w) const;

  // s(T) for data y (size N); on failure *value is NaN.
  SplineStatus Evaluate(const std::vector<double>& y, double temperature_c, double* value) const;

  // Interval j (0-based) with T_j ≤ T ≤ T_{j+1} (T = T_N gives N − 2), or
  // -1 outside [T_1, T_N].
  int Interval(double temperature_c) const;

  const std::vector<double>& knots_c() const { return knots_; }

 private:
  std::vector<double> knots_;
  // Second derivatives of the spline at the knots as a linear map of the
  // data: M = G y (rows 0 and N − 1 are zero: natural ends).
  Eigen::MatrixXd second_derivative_map_;
};

}  // namespace fastcal::interp
