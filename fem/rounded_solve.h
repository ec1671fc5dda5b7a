// Triangular solves with a supernodal Cholesky factor L (LL') stored in single
// precision, arithmetic in double: the kernels of SparseCholesky::SolveRounded.
// Layout (CHOLMOD's supernodal one): supernode s holds columns super[s] ..
// super[s+1]-1 as a dense column-major block of nsrow = pi[s+1] - pi[s] rows (their
// indices rows[pi[s] ..]) by nscol columns at l + px[s]; its top nscol x nscol part is
// the lower-triangular diagonal block (the strict upper part and the diagonal itself are
// not read: the reciprocals of the diagonal come in double).
// Internal to fem/. Compiled with -O3 and one clone per instruction-set level (AVX-512,
// AVX2+FMA, baseline), chosen when the program loads.
#pragma once

namespace fastcal::fem::internal {

struct SupernodalPattern {
  int nsuper = 0;
  const int* super = nullptr;
  const int* pi = nullptr;
  const int* px = nullptr;
  const int* rows = nullptr;
};

// y <- L^-1 y. inv_diag: 1 / L(j, j) per column. scratch: at least the largest nsrow doubles.
void RoundedForwardSolve(const SupernodalPattern& p, const float* l, const double* inv_diag, double* y, double* scratch);
// y <- L^-T y. As above.
void RoundedBackwardSolve(const SupernodalPattern& p, const float* l, const double* inv_diag, double* y, double* scratch);

}  // namespace fastcal::fem::internal
