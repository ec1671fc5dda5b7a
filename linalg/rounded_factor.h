// A single-precision copy of a supernodal Cholesky factor, for preconditioning.
//
// The triangular solves of a Newton-Krylov iteration read the whole factor twice per
// CG iteration; stored in single precision (each entry rounded to a relative 6e-8,
// the arithmetic in double) they move half the data. The copy also takes low-rank
// updates and downdates itself (M <- M +- c c^T, along the elimination-tree path of
// each column, in the supernodal layout), so that a factor kept in step with cables
// going slack or taut needs neither CHOLMOD's conversion to a simplicial LDL' factor
// nor its modification routines, nor a new copy after them.
//
// Exactness: the copy is a preconditioner, M_rounded = L_r L_r^T with |L_r - L| <=
// 6e-8 |L| entrywise after Assign; every modification rounds the entries it changes
// again. A solve with it agrees with the double one to ~kappa * 1e-7.
#pragma once

#include "linalg/sparse_cholesky.h"

#include <vector>

namespace fastcal::linalg {

class RoundedFactor {
 public:
  // Copies the factor of `chol`; false (and invalid) if it holds no numeric supernodal
  // LL' factor (a simplicial analysis, or one converted by SparseCholesky::Modify).
  bool Assign(const SparseCholesky& chol);
  bool valid() const { return valid_; }
  void Invalidate() { valid_ = false; }
  int n() const { return n_; }
  // x = M^-1 b with the copy (rows in A's numbering). b and x may alias. Requires valid().
  void Solve(const double* b, double* x) const;
  // M <- M + C C^T (update) or M - C C^T (downdate), one rank-1 change per column (rows
  // in A's numbering, distinct, within the pattern of one column of A's lower triangle
  // closure, as SparseCholesky::Modify requires). Returns false, and leaves the copy
  // invalid, if a downdate leaves a pivot non-positive. Requires valid().
  bool Modify(bool update, const std::vector<SparseColumn>& columns);
  int num_modified_columns() const { return num_modified_columns_; }

 private:
  bool Rank1(bool update, const SparseColumn& column);
  int n_ = 0, nsuper_ = 0;
  std::vector<int> super_, pi_, rows_, perm_, inverse_perm_, column_supernode_;
  std::vector<long> column_start_;       // per column: its entries below the diagonal in l_
  std::vector<float> l_;                 // packed columns (rounded_solve.h)
  std::vector<double> diag_, inv_diag_;  // L(j, j) and its reciprocal, per column
  std::vector<double> w_;                // a column being applied (zero between calls)
  mutable std::vector<double> work_, scratch_;
  bool valid_ = false;
  int num_modified_columns_ = 0;
};

}  // namespace fastcal::linalg
