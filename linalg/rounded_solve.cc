#include "linalg/rounded_solve.h"

#include <cmath>

namespace fastcal::linalg::internal {

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define FASTCAL_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define FASTCAL_CLONES
#endif

// Per supernode, the rectangular part below the diagonal block is one matrix-vector
// product (independent axpys or dot products over its contiguous columns); only the
// small diagonal block is solved column by column.

FASTCAL_CLONES
void RoundedForwardSolve(const SupernodalPattern& p, const float* l, const double* inv_diag, double* y, double* t) {
  for (int sn = 0; sn < p.nsuper; ++sn) {
    const int k1 = p.super[sn], nscol = p.super[sn + 1] - k1, nsrow = p.pi[sn + 1] - p.pi[sn], nbelow = nsrow - nscol;
    const int* below_rows = p.rows + p.pi[sn] + nscol;
    double* ys = y + k1;
    for (int c = 0; c < nscol; ++c) {
      const float* col = l + p.column_start[k1 + c];  // rows c+1 .. nsrow-1
      const double v = ys[c] * inv_diag[k1 + c];
      ys[c] = v;
      for (int r = c + 1; r < nscol; ++r) ys[r] -= static_cast<double>(col[r - c - 1]) * v;
    }
    for (int r = 0; r < nbelow; ++r) t[r] = 0.0;
    for (int c = 0; c < nscol; ++c) {
      const float* below = l + p.column_start[k1 + c] + (nscol - c - 1);
      const double v = ys[c];
      for (int r = 0; r < nbelow; ++r) t[r] += static_cast<double>(below[r]) * v;
    }
    for (int r = 0; r < nbelow; ++r) y[below_rows[r]] -= t[r];
  }
}

FASTCAL_CLONES
void RoundedBackwardSolve(const SupernodalPattern& p, const float* l, const double* inv_diag, double* y, double* t) {
  for (int sn = p.nsuper - 1; sn >= 0; --sn) {
    const int k1 = p.super[sn], nscol = p.super[sn + 1] - k1, nsrow = p.pi[sn + 1] - p.pi[sn], nbelow = nsrow - nscol;
    const int* below_rows = p.rows + p.pi[sn] + nscol;
    double* ys = y + k1;
    for (int r = 0; r < nbelow; ++r) t[r] = y[below_rows[r]];
    for (int c = 0; c < nscol; ++c) {
      const float* below = l + p.column_start[k1 + c] + (nscol - c - 1);
      double acc = 0;
      for (int r = 0; r < nbelow; ++r) acc += static_cast<double>(below[r]) * t[r];
      ys[c] -= acc;
    }
    for (int c = nscol - 1; c >= 0; --c) {
      const float* col = l + p.column_start[k1 + c];
      double acc = 0;
      for (int r = c + 1; r < nscol; ++r) acc += static_cast<double>(col[r - c - 1]) * ys[r];
      ys[c] = (ys[c] - acc) * inv_diag[k1 + c];
    }
  }
}

FASTCAL_CLONES
bool RoundedRank1Supernode(int k1, int nscol, int nsrow, int c0, int sign, const long* column_start, float* l, double* diag,
                           double* inv_diag, double* g) {
  for (int c = c0; c < nscol; ++c) {
    const double wj = g[c];
    if (wj == 0.0) continue;
    const double ljj = diag[k1 + c];
    const double r2 = ljj * ljj + sign * wj * wj;
    if (!(r2 > 0.0) || !std::isfinite(r2)) return false;
    const double r = std::sqrt(r2);
    const double cc = r / ljj, ss = wj / ljj, inv_cc = ljj / r, sss = sign * ss;
    diag[k1 + c] = r;
    inv_diag[k1 + c] = 1.0 / r;
    g[c] = 0.0;
    float* col = l + column_start[k1 + c] - (c + 1);  // col[q]: row position q > c
    for (int q = c + 1; q < nsrow; ++q) {
      const double lnew = (static_cast<double>(col[q]) + sss * g[q]) * inv_cc;
      g[q] = cc * g[q] - ss * lnew;
      col[q] = static_cast<float>(lnew);
    }
  }
  return true;
}

}  // namespace fastcal::linalg::internal
