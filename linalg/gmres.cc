#include "linalg/gmres.h"

#include <cmath>
#include <vector>

namespace fastcal::linalg {

bool GmresOptions::Check(std::string* why) const {
  if (max_iterations < 1) {
    if (why) *why = "GmresOptions.max_iterations must be >= 1";
    return false;
  }
  if (!(relative_tolerance > 0 && relative_tolerance < 1)) {
    if (why) *why = "GmresOptions.relative_tolerance must be in (0, 1)";
    return false;
  }
  return true;
}

GmresSummary Gmres::Solve(const LinearOperator& a, const LinearOperator& m_inv, const Eigen::VectorXd& b, const GmresOptions& options,
                          Eigen::VectorXd* x_out) {
  GmresSummary sum;
  Eigen::VectorXd& x = *x_out;
  const int n = static_cast<int>(b.size());
  const int k_max = options.max_iterations;
  x.setZero(n);
  const double beta = b.norm();
  if (beta == 0) {
    sum.converged = true;
    sum.relative_residual = 0;
    return sum;
  }
  if (v_.rows() != n || v_.cols() < k_max + 1) {
    v_.resize(n, k_max + 1);
    z_.resize(n, k_max);
    h_.resize(k_max + 1, k_max);
  }
  std::vector<double> cs(k_max), sn(k_max), g(k_max + 1, 0.0);
  v_.col(0) = b / beta;
  g[0] = beta;
  Eigen::VectorXd zj(n), w(n);
  int k = 0;
  for (; k < k_max; ++k) {
    m_inv(v_.col(k), &zj);
    z_.col(k) = zj;
    a(zj, &w);
    ++sum.iterations;
    for (int i = 0; i <= k; ++i) {  // modified Gram-Schmidt
      h_(i, k) = w.dot(v_.col(i));
      w -= h_(i, k) * v_.col(i);
    }
    const double hk1 = w.norm();
    h_(k + 1, k) = hk1;
    for (int i = 0; i < k; ++i) {  // previous rotations
      const double t = cs[i] * h_(i, k) + sn[i] * h_(i + 1, k);
      h_(i + 1, k) = -sn[i] * h_(i, k) + cs[i] * h_(i + 1, k);
      h_(i, k) = t;
    }
    const double r = std::hypot(h_(k, k), hk1);
    cs[k] = r > 0 ? h_(k, k) / r : 1.0;
    sn[k] = r > 0 ? hk1 / r : 0.0;
    h_(k, k) = r;
    h_(k + 1, k) = 0;
    g[k + 1] = -sn[k] * g[k];
    g[k] = cs[k] * g[k];
    sum.relative_residual = std::abs(g[k + 1]) / beta;
    if (!std::isfinite(sum.relative_residual)) break;
    if (sum.relative_residual <= options.relative_tolerance || hk1 == 0) {
      ++k;
      sum.converged = true;
      break;
    }
    v_.col(k + 1) = w / hk1;
  }
  // x = Z y with H y = g (upper triangular, k columns).
  std::vector<double> y(k, 0.0);
  for (int i = k - 1; i >= 0; --i) {
    double t = g[i];
    for (int j = i + 1; j < k; ++j) t -= h_(i, j) * y[j];
    y[i] = h_(i, i) != 0 ? t / h_(i, i) : 0.0;
  }
  for (int j = 0; j < k; ++j) x += y[j] * z_.col(j);
  if (!std::isfinite(sum.relative_residual)) {
    x.setZero(n);
    sum.converged = false;
  }
  return sum;
}

}  // namespace fastcal::linalg
