// Sparse LU (UMFPACK) of a square unsymmetric matrix (the calibration's coupled
// Jacobian), for use as a direct solver and as a GMRES preconditioner: the symbolic
// analysis is done once for the fixed pattern, solves use no iterative refinement
// (about 5x cheaper than a refined solve; an outer Krylov iteration corrects the
// residual) and a preallocated workspace. The factor does not refer to the matrix values after
// Factorize, so the caller may overwrite them while the factor is in use as a
// preconditioner. Deterministic for a given input when BLAS runs single-threaded.
#pragma once

#include <Eigen/Core>

#include <memory>
#include <vector>

namespace fastcal::linalg {

class SparseLU {
 public:
  SparseLU();
  ~SparseLU();
  SparseLU(const SparseLU&) = delete;
  SparseLU& operator=(const SparseLU&) = delete;

  // Symbolic analysis of the full compressed-column pattern (sorted row indices); the
  // pattern arrays must outlive this object. Throws std::runtime_error on failure.
  void Analyze(int n, const std::vector<int>& col_ptr, const std::vector<int>& row_idx, const std::vector<double>& values);
  bool analysed() const;
  // Numeric factorisation; false if singular (then has_factor() is false).
  bool Factorize(const std::vector<double>& values);
  bool has_factor() const;
  // Drops the numeric factor (keeps the analysis).
  void Clear();
  // x = A^-1 b with the last factor, without iterative refinement.
  void Solve(const Eigen::VectorXd& b, Eigen::VectorXd* x) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fastcal::linalg
