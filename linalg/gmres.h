// Restarted-free, right-preconditioned GMRES (flexible form: the preconditioned
// basis is stored, so the solution needs no extra preconditioner application), with
// modified Gram-Schmidt and Givens rotations. Deterministic: the same inputs give
// bit-identical outputs (no threading, fixed operation order).
//
// Used by the calibration's inexact Newton to solve the coupled (u, s) system with an
// LU factorisation of a nearby Jacobian as the preconditioner.
#pragma once

#include <Eigen/Core>

#include <functional>
#include <string>

namespace fastcal::linalg {

struct GmresOptions {
  int max_iterations = 40;           // Krylov dimension (no restart)
  double relative_tolerance = 1e-6;  // stop when |b - A x|_2 <= this |b|_2
  bool Check(std::string* why) const;
};

struct GmresSummary {
  bool converged = false;
  int iterations = 0;              // operator (and preconditioner) applications
  double relative_residual = 1.0;  // |b - A x|_2 / |b|_2 as estimated by the recurrence
};

// y = op(x) for vectors of the system's size.
using LinearOperator = std::function<void(const Eigen::VectorXd& x, Eigen::VectorXd* y)>;

class Gmres {
 public:
  // Solves A x = b from x = 0 with right preconditioner M (m_inv applies M^-1). On
  // return x holds the best iterate whether or not it converged. A zero b gives x = 0.
  GmresSummary Solve(const LinearOperator& a, const LinearOperator& m_inv, const Eigen::VectorXd& b, const GmresOptions& options,
                     Eigen::VectorXd* x);

 private:
  Eigen::MatrixXd v_, z_, h_;  // workspace kept between solves
};

}  // namespace fastcal::linalg
