// Triangular solves with, and rank-1 modifications of, a supernodal Cholesky factor L
// (LL') stored in single precision, arithmetic in double: the kernels of RoundedFactor.
// Layout: supernode s holds columns super[s] .. super[s+1]-1 of nsrow = pi[s+1] - pi[s]
// rows (their indices rows[pi[s] ..], the supernode's own columns first); column j at
// position c of its supernode stores its entries below the diagonal, rows c+1 ..
// nsrow-1 of the supernode, contiguously from l + column_start[j]. The diagonal comes
// apart, in double (diag, inv_diag).
// Internal to fem/. Compiled with -O3 and one clone per instruction-set level (AVX-512,
// AVX2+FMA, baseline), chosen when the program loads.
#pragma once

namespace fastcal::linalg::internal {

struct SupernodalPattern {
  int nsuper = 0;
  const int* super = nullptr;
  const int* pi = nullptr;
  const int* rows = nullptr;
  const long* column_start = nullptr;
};

// y <- L^-1 y. inv_diag: 1 / L(j, j) per column. scratch: at least the largest nsrow doubles.
void RoundedForwardSolve(const SupernodalPattern& p, const float* l, const double* inv_diag, double* y, double* scratch);
// y <- L^-T y. As above.
void RoundedBackwardSolve(const SupernodalPattern& p, const float* l, const double* inv_diag, double* y, double* scratch);

// One supernode's part of a rank-1 update (sign +1) or downdate (-1) of L L^T by w w^T,
// columns k1+c0 .. k1+nscol-1 (LINPACK's dchud/dchdd, column by column): g holds w on
// the supernode's rows (positions 0 .. nsrow-1; the own columns first) and leaves with
// the part of w that passes on to the rows below (own columns zeroed). diag and
// inv_diag: L(j, j) and 1 / L(j, j) per column, updated. Returns false if a downdate
// leaves a pivot non-positive (the supernode is then partly modified).
bool RoundedRank1Supernode(int k1, int nscol, int nsrow, int c0, int sign, const long* column_start, float* l, double* diag,
                           double* inv_diag, double* g);

}  // namespace fastcal::linalg::internal
