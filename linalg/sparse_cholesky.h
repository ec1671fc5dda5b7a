// Sparse Cholesky factorisation of a symmetric positive-definite matrix through
// CHOLMOD, with the symbolic analysis (fill-reducing ordering, elimination tree,
// supernodes) done once for a fixed pattern and reused by every numeric
// factorisation. The pattern is the lower triangle in compressed-column form.
// Low-rank modification (update / downdate) of the factor is supported through
// CHOLMOD's Modify module; it works on a simplicial LDL' factor, to which a
// supernodal factor is converted on the first modification.
// An object keeps workspace between calls (Solve included): use one per thread.
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

namespace fastcal::linalg {

struct SparseCholeskyOptions {
  enum class Ordering { kAuto, kAmd, kMetis, kNesdis };
  // Fill-reducing ordering. kAuto: CHOLMOD's default (AMD, METIS if AMD fills much).
  Ordering ordering = Ordering::kAuto;
  // Supernodal (BLAS-3) numeric factorisation; false: simplicial (left-looking) LL'.
  bool supernodal = true;
  // Run CHOLMOD's OpenMP loops on the calling thread only, without opening teams
  // (fem/serial_openmp.h, scoped to each call). This CHOLMOD opens teams of a
  // compiled-in 4 threads per supernode, which for ~10^4 DOFs costs several times more
  // than it saves, far more on a loaded machine; even one-thread teams cost ~25 % of a
  // factorisation.
  bool serial = true;
  bool Check(std::string* why) const;
};

// One column of a low-rank modification C: entries (row, value) of the
// original (unpermuted) matrix, rows distinct.
struct SparseColumn {
  std::vector<int> rows;
  std::vector<double> values;
};

// Read access to a numeric supernodal LL' factor of P A P' (valid == false otherwise):
// supernode s holds columns super[s] .. super[s+1]-1 as a dense column-major block of
// nsrow = pi[s+1] - pi[s] rows (their indices rows[pi[s] ..], sorted, the block's own
// columns first) at x + px[s]; the top nscol x nscol part is the lower-triangular
// diagonal block. Row k of P A P' is row perm[k] of A. Invalidated by any non-const call.
struct SupernodalFactorView {
  bool valid() const { return x != nullptr; }
  int n = 0, nsuper = 0;
  const int* super = nullptr;
  const int* pi = nullptr;
  const int* px = nullptr;
  const int* rows = nullptr;
  const double* x = nullptr;
  size_t xsize = 0;
  const int* perm = nullptr;
};

class SparseCholesky {
 public:
  explicit SparseCholesky(const SparseCholeskyOptions& options = {});
  ~SparseCholesky();
  SparseCholesky(const SparseCholesky&) = delete;
  SparseCholesky& operator=(const SparseCholesky&) = delete;

  // Symbolic analysis of the n x n pattern (lower triangle, sorted row indices per
  // column). The arrays must stay alive and unchanged while this object is used.
  void Analyze(int n, const std::vector<int>& col_ptr, const std::vector<int>& row_idx);
  // Numeric factorisation of A + shift*I with the analysed pattern; `values` has one
  // entry per pattern entry. Returns false if the matrix is not positive definite
  // (the factor is then unusable).
  bool Factorize(const std::vector<double>& values, double shift = 0.0);
  // x = M^-1 b with the current factor M (the last factorisation, modified by any
  // later Modify calls). b and x may alias. Uses workspace kept by the object.
  void Solve(const double* b, double* x) const;
  // Replaces the factor of M by the factor of M + C C^T (update) or M - C C^T
  // (downdate), C = the given columns (any number; CHOLMOD takes 8 at a time). The
  // rows of every column must lie in the pattern of one column of the analysed
  // matrix's lower triangle closure (true for any element's DOFs), so that the
  // factor's pattern does not grow. Returns false if the result is not positive
  // definite; the factor is then unusable until the next Factorize.
  bool Modify(bool update, const std::vector<SparseColumn>& columns);
  // Converts the current factor to the simplicial LDL' form that Modify works on (a
  // no-op if it is already), so that a later first Modify does not pay for it.
  void MakeModifiable();
  // The current factor, if it is a numeric supernodal LL' one (a supernodal analysis,
  // factorised and not converted or modified since).
  SupernodalFactorView supernodal_factor() const;
  int num_factorizations() const { return num_factorizations_; }
  int num_modified_columns() const { return num_modified_columns_; }
  // Nonzeros of the factor L (fill), for reports.
  long factor_nonzeros() const;
  // Floating-point operations of one numeric factorisation (CHOLMOD's estimate).
  double factor_flops() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int num_factorizations_ = 0;
  int num_modified_columns_ = 0;
};

}  // namespace fastcal::linalg
