#include "linalg/rounded_factor.h"

#include "linalg/rounded_solve.h"

#include <algorithm>
#include <stdexcept>

namespace fastcal::linalg {

bool RoundedFactor::Assign(const SparseCholesky& chol) {
  valid_ = false;
  const SupernodalFactorView f = chol.supernodal_factor();
  if (!f.valid()) return false;
  n_ = f.n;
  nsuper_ = f.nsuper;
  super_.assign(f.super, f.super + nsuper_ + 1);
  pi_.assign(f.pi, f.pi + nsuper_ + 1);
  rows_.assign(f.rows, f.rows + pi_[nsuper_]);
  perm_.assign(f.perm, f.perm + n_);
  inverse_perm_.assign(n_, 0);
  for (int k = 0; k < n_; ++k) inverse_perm_[perm_[k]] = k;
  column_supernode_.assign(n_, 0);
  int max_rows = 0;
  for (int sn = 0; sn < nsuper_; ++sn) {
    for (int j = super_[sn]; j < super_[sn + 1]; ++j) column_supernode_[j] = sn;
    max_rows = std::max(max_rows, pi_[sn + 1] - pi_[sn]);
  }
  // Packed: each column's entries below its diagonal, contiguously.
  column_start_.resize(n_ + 1);
  long at = 0;
  for (int sn = 0; sn < nsuper_; ++sn) {
    const int nsrow = pi_[sn + 1] - pi_[sn];
    for (int j = super_[sn]; j < super_[sn + 1]; ++j) {
      column_start_[j] = at;
      at += nsrow - (j - super_[sn]) - 1;
    }
  }
  column_start_[n_] = at;
  l_.resize(at);
  diag_.resize(n_);
  inv_diag_.resize(n_);
  for (int sn = 0; sn < nsuper_; ++sn) {
    const int nsrow = pi_[sn + 1] - pi_[sn];
    for (int j = super_[sn]; j < super_[sn + 1]; ++j) {
      const int c = j - super_[sn];
      const double* col = f.x + f.px[sn] + static_cast<size_t>(c) * nsrow;
      diag_[j] = col[c];
      inv_diag_[j] = 1.0 / col[c];
      float* out = l_.data() + column_start_[j];
      for (int q = c + 1; q < nsrow; ++q) out[q - c - 1] = static_cast<float>(col[q]);
    }
  }
  w_.assign(n_, 0.0);
  work_.assign(n_, 0.0);
  scratch_.assign(max_rows, 0.0);
  valid_ = true;
  return true;
}

void RoundedFactor::Solve(const double* b, double* x) const {
  if (!valid_) throw std::logic_error("RoundedFactor::Solve without a valid factor");
  internal::SupernodalPattern p;
  p.nsuper = nsuper_;
  p.super = super_.data();
  p.pi = pi_.data();
  p.column_start = column_start_.data();
  p.rows = rows_.data();
  double* y = work_.data();
  for (int k = 0; k < n_; ++k) y[k] = b[perm_[k]];
  internal::RoundedForwardSolve(p, l_.data(), inv_diag_.data(), y, scratch_.data());
  internal::RoundedBackwardSolve(p, l_.data(), inv_diag_.data(), y, scratch_.data());
  for (int k = 0; k < n_; ++k) x[perm_[k]] = y[k];
}

bool RoundedFactor::Rank1(bool update, const SparseColumn& column) {
  if (column.rows.size() != column.values.size()) throw std::invalid_argument("RoundedFactor::Modify: rows and values differ in size");
  int j0 = n_;
  for (size_t q = 0; q < column.rows.size(); ++q) {
    const int row = column.rows[q];
    if (row < 0 || row >= n_) throw std::out_of_range("RoundedFactor::Modify: row out of range");
    const int k = inverse_perm_[row];
    w_[k] = column.values[q];
    j0 = std::min(j0, k);
  }
  if (j0 == n_) return true;
  // Up the elimination tree from the column of w's first entry: every supernode on
  // the path, from the column where the path enters it.
  int sn = column_supernode_[j0], c0 = j0 - super_[sn];
  double* g = scratch_.data();
  bool ok = true;
  while (true) {
    const int k1 = super_[sn], nscol = super_[sn + 1] - k1, nsrow = pi_[sn + 1] - pi_[sn];
    const int* rows = rows_.data() + pi_[sn];
    for (int q = c0; q < nsrow; ++q) g[q] = w_[rows[q]];
    ok = internal::RoundedRank1Supernode(k1, nscol, nsrow, c0, update ? 1 : -1, column_start_.data(), l_.data(), diag_.data(),
                                         inv_diag_.data(), g);
    for (int q = c0; q < nscol; ++q) w_[rows[q]] = 0.0;
    for (int q = nscol; q < nsrow; ++q) w_[rows[q]] = ok ? g[q] : 0.0;
    if (!ok || nsrow == nscol) break;
    const int parent_column = rows[nscol];
    sn = column_supernode_[parent_column];
    c0 = parent_column - super_[sn];
  }
  if (!ok) {
    std::fill(w_.begin(), w_.end(), 0.0);
    valid_ = false;
  }
  return ok;
}

bool RoundedFactor::Modify(bool update, const std::vector<SparseColumn>& columns) {
  if (!valid_) throw std::logic_error("RoundedFactor::Modify without a valid factor");
  for (const SparseColumn& c : columns) {
    ++num_modified_columns_;
    if (!Rank1(update, c)) return false;
  }
  return true;
}

}  // namespace fastcal::linalg
