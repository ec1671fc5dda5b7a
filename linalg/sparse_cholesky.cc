#include "linalg/sparse_cholesky.h"

#include "linalg/serial_openmp.h"

#include <cholmod.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <numeric>
#include <stdexcept>

namespace fastcal::linalg {

bool SparseCholeskyOptions::Check(std::string* why) const {
  const int o = static_cast<int>(ordering);
  if (o < 0 || o > static_cast<int>(Ordering::kNesdis)) {
    if (why) *why = "ordering must be one of kAuto, kAmd, kMetis, kNesdis (is " + std::to_string(o) + ")";
    return false;
  }
  return true;
}

struct SparseCholesky::Impl {
  cholmod_common common;
  // The matrix handed to CHOLMOD: the lower triangle of P A P' (P the fill-reducing
  // ordering, found by a first analysis of A), analysed with the natural ordering, so
  // that CHOLMOD factorises it as it is instead of permuting and transposing A (two
  // transposes) at every factorisation.
  cholmod_sparse a;  // wraps p_col_ptr, p_row_idx, values; never freed by CHOLMOD
  std::vector<int> p_col_ptr, p_row_idx;
  std::vector<int> from_original;  // entry k of P A P' is entry from_original[k] of the caller's A
  cholmod_factor* factor = nullptr;
  cholmod_factor* symbolic = nullptr;  // the analysis, to return to after a conversion to LDL'
  // Reused by cholmod_solve2: solution and workspace.
  cholmod_dense* x = nullptr;
  cholmod_dense* y = nullptr;
  cholmod_dense* e = nullptr;
  std::vector<double> values;        // of P A P', lower triangle
  std::vector<int> perm;             // row k of P A P' is row perm[k] of A
  std::vector<int> inverse_perm;     // original row -> row of P A P'
  mutable std::vector<double> work;  // a permuted right-hand side
  double flops = 0;
  int n = 0;
  bool serial = true;
  Impl() {
    cholmod_start(&common);
    common.print = 0;
    common.error_handler = nullptr;
    std::memset(&a, 0, sizeof(a));
  }
  ~Impl() {
    FreeFactors();
    cholmod_finish(&common);
  }
  void FreeFactors() {
    if (factor) cholmod_free_factor(&factor, &common);
    if (symbolic) cholmod_free_factor(&symbolic, &common);
    if (x) cholmod_free_dense(&x, &common);
    if (y) cholmod_free_dense(&y, &common);
    if (e) cholmod_free_dense(&e, &common);
  }
};

SparseCholesky::SparseCholesky(const SparseCholeskyOptions& options) : impl_(std::make_unique<Impl>()) {
  std::string why;
  if (!options.Check(&why)) throw std::invalid_argument("SparseCholeskyOptions: " + why);
  cholmod_common& c = impl_->common;
  switch (options.ordering) {
    case SparseCholeskyOptions::Ordering::kAuto:
      break;
    case SparseCholeskyOptions::Ordering::kAmd:
      c.nmethods = 1, c.method[0].ordering = CHOLMOD_AMD;
      break;
    case SparseCholeskyOptions::Ordering::kMetis:
      c.nmethods = 1, c.method[0].ordering = CHOLMOD_METIS;
      break;
    case SparseCholeskyOptions::Ordering::kNesdis:
      c.nmethods = 1, c.method[0].ordering = CHOLMOD_NESDIS;
      break;
  }
  c.postorder = 1;
  impl_->serial = options.serial;
  c.supernodal = options.supernodal ? CHOLMOD_SUPERNODAL : CHOLMOD_SIMPLICIAL;
}
SparseCholesky::~SparseCholesky() = default;

void SparseCholesky::Analyze(int n, const std::vector<int>& col_ptr, const std::vector<int>& row_idx) {
  Impl& m = *impl_;
  m.FreeFactors();
  m.n = n;
  if (static_cast<int>(col_ptr.size()) != n + 1 || col_ptr[n] != static_cast<int>(row_idx.size()))
    throw std::invalid_argument("SparseCholesky::Analyze: col_ptr does not match n and row_idx");
  const SerialOpenMp serial(m.serial);
  // 1. The fill-reducing ordering (postordered) of A.
  cholmod_sparse a0;
  std::memset(&a0, 0, sizeof(a0));
  a0.nrow = a0.ncol = static_cast<size_t>(n);
  a0.nzmax = row_idx.size();
  a0.p = const_cast<int*>(col_ptr.data());
  a0.i = const_cast<int*>(row_idx.data());
  a0.stype = -1;  // lower triangle stored
  a0.itype = CHOLMOD_INT;
  a0.xtype = CHOLMOD_PATTERN;
  a0.dtype = CHOLMOD_DOUBLE;
  a0.sorted = 1;
  a0.packed = 1;
  cholmod_factor* ordering = nullptr;
  {
    // METIS, as this CHOLMOD calls it (METIS and NESDIS orderings, and kAuto when AMD
    // fills much), is not safe to run from two threads at once: two calibration
    // threads analysing at the same time got wrong orderings. One analysis at a time.
    static std::mutex analysis_mutex;
    const std::lock_guard<std::mutex> lock(analysis_mutex);
    ordering = cholmod_analyze(&a0, &m.common);
  }
  if (!ordering || m.common.status < CHOLMOD_OK) throw std::runtime_error("CHOLMOD analysis failed");
  m.perm.assign(static_cast<const int*>(ordering->Perm), static_cast<const int*>(ordering->Perm) + n);
  cholmod_free_factor(&ordering, &m.common);
  m.inverse_perm.assign(n, 0);
  for (int k = 0; k < n; ++k) m.inverse_perm[m.perm[k]] = k;
  // 2. The lower triangle of P A P' (rows sorted) and where each entry comes from.
  std::vector<int> count(n + 1, 0);
  for (int j = 0; j < n; ++j)
    for (int q = col_ptr[j]; q < col_ptr[j + 1]; ++q) ++count[std::min(m.inverse_perm[row_idx[q]], m.inverse_perm[j])];
  m.p_col_ptr.assign(n + 1, 0);
  for (int j = 0; j < n; ++j) m.p_col_ptr[j + 1] = m.p_col_ptr[j] + count[j];
  std::vector<std::pair<int, int>> entries(row_idx.size());  // (row, original entry), by permuted column
  std::vector<int> fill(m.p_col_ptr.begin(), m.p_col_ptr.end() - 1);
  for (int j = 0; j < n; ++j)
    for (int q = col_ptr[j]; q < col_ptr[j + 1]; ++q) {
      const int pi = m.inverse_perm[row_idx[q]], pj = m.inverse_perm[j];
      entries[fill[std::min(pi, pj)]++] = {std::max(pi, pj), q};
    }
  m.p_row_idx.resize(row_idx.size());
  m.from_original.resize(row_idx.size());
  for (int j = 0; j < n; ++j) {
    std::sort(entries.begin() + m.p_col_ptr[j], entries.begin() + m.p_col_ptr[j + 1]);
    for (int q = m.p_col_ptr[j]; q < m.p_col_ptr[j + 1]; ++q) m.p_row_idx[q] = entries[q].first, m.from_original[q] = entries[q].second;
  }
  m.values.assign(row_idx.size(), 0.0);
  cholmod_sparse& a = m.a;
  a = a0;
  a.p = m.p_col_ptr.data();
  a.i = m.p_row_idx.data();
  a.x = m.values.data();
  a.xtype = CHOLMOD_REAL;
  // 3. Its analysis with the natural ordering (it is already ordered and postordered).
  const int saved_nmethods = m.common.nmethods, saved_ordering = m.common.method[0].ordering, saved_post = m.common.postorder;
  m.common.nmethods = 1;
  m.common.method[0].ordering = CHOLMOD_NATURAL;
  m.common.postorder = 0;
  m.factor = cholmod_analyze(&a, &m.common);
  m.common.nmethods = saved_nmethods, m.common.method[0].ordering = saved_ordering, m.common.postorder = saved_post;
  if (!m.factor || m.common.status < CHOLMOD_OK) throw std::runtime_error("CHOLMOD analysis of the ordered matrix failed");
  if (m.factor->ordering != CHOLMOD_NATURAL) throw std::logic_error("CHOLMOD: the ordered matrix was reordered");
  m.flops = m.common.fl;
  m.symbolic = cholmod_copy_factor(m.factor, &m.common);
  if (!m.symbolic) throw std::runtime_error("CHOLMOD: out of memory copying the analysis");
  m.work.assign(n, 0.0);
}

bool SparseCholesky::Factorize(const std::vector<double>& values, double shift) {
  Impl& m = *impl_;
  if (!m.factor) throw std::logic_error("SparseCholesky::Factorize before Analyze");
  // A factor converted to simplicial LDL' by Modify goes back to the analysed
  // (supernodal) form, whose numeric factorisation is faster.
  if (m.factor->is_super != m.symbolic->is_super) {
    cholmod_free_factor(&m.factor, &m.common);
    m.factor = cholmod_copy_factor(m.symbolic, &m.common);
    if (!m.factor) throw std::runtime_error("CHOLMOD: out of memory copying the analysis");
  }
  if (values.size() != m.values.size()) throw std::invalid_argument("SparseCholesky::Factorize: values do not match the pattern");
  for (size_t q = 0; q < m.values.size(); ++q) m.values[q] = values[m.from_original[q]];
  ++num_factorizations_;
  const SerialOpenMp serial(m.serial);
  double beta[2] = {shift, 0.0};
  const int ok =
      shift != 0.0 ? cholmod_factorize_p(&m.a, beta, nullptr, 0, m.factor, &m.common) : cholmod_factorize(&m.a, m.factor, &m.common);
  return ok && m.common.status == CHOLMOD_OK && m.factor->minor == m.factor->n;
}

void SparseCholesky::Solve(const double* b, double* x) const {
  Impl& m = *impl_;
  for (int k = 0; k < m.n; ++k) m.work[k] = b[m.perm[k]];
  cholmod_dense bd;
  std::memset(&bd, 0, sizeof(bd));
  bd.nrow = static_cast<size_t>(m.n);
  bd.ncol = 1;
  bd.nzmax = bd.nrow;
  bd.d = bd.nrow;
  bd.x = m.work.data();
  bd.xtype = CHOLMOD_REAL;
  bd.dtype = CHOLMOD_DOUBLE;
  const SerialOpenMp serial(m.serial);
  if (!cholmod_solve2(CHOLMOD_A, m.factor, &bd, nullptr, &m.x, nullptr, &m.y, &m.e, &m.common))
    throw std::runtime_error("CHOLMOD solve failed");
  const double* xp = static_cast<const double*>(m.x->x);
  for (int k = 0; k < m.n; ++k) x[m.perm[k]] = xp[k];
}

bool SparseCholesky::Modify(bool update, const std::vector<SparseColumn>& columns) {
  Impl& m = *impl_;
  if (!m.factor || m.factor->xtype == CHOLMOD_PATTERN) throw std::logic_error("SparseCholesky::Modify without a factor");
  if (columns.empty()) return true;
  MakeModifiable();
  const SerialOpenMp serial(m.serial);
  // C in the factor's row order (rows of P A P'), sorted within each column.
  size_t nnz = 0;
  for (const SparseColumn& col : columns) nnz += col.rows.size();
  cholmod_sparse* c = cholmod_allocate_sparse(m.n, columns.size(), nnz, /*sorted=*/1, /*packed=*/1, /*stype=*/0, CHOLMOD_REAL, &m.common);
  if (!c) throw std::runtime_error("CHOLMOD: out of memory for an update");
  int* cp = static_cast<int*>(c->p);
  int* ci = static_cast<int*>(c->i);
  double* cx = static_cast<double*>(c->x);
  std::vector<std::pair<int, double>> entries;
  int at = 0;
  for (size_t k = 0; k < columns.size(); ++k) {
    const SparseColumn& col = columns[k];
    if (col.rows.size() != col.values.size()) throw std::invalid_argument("SparseCholesky::Modify: rows and values differ in size");
    entries.clear();
    for (size_t q = 0; q < col.rows.size(); ++q) {
      if (col.rows[q] < 0 || col.rows[q] >= m.n) throw std::out_of_range("SparseCholesky::Modify: row out of range");
      entries.emplace_back(m.inverse_perm[col.rows[q]], col.values[q]);
    }
    std::sort(entries.begin(), entries.end());
    cp[k] = at;
    for (const auto& [row, value] : entries) ci[at] = row, cx[at] = value, ++at;
  }
  cp[columns.size()] = at;
  const int ok = cholmod_updown(update ? 1 : 0, c, m.factor, &m.common);
  cholmod_free_sparse(&c, &m.common);
  num_modified_columns_ += static_cast<int>(columns.size());
  if (!ok || m.common.status < CHOLMOD_OK) return false;
  // Positive definite iff every pivot of D is positive (the diagonal entry comes first in each column).
  const int* lp = static_cast<const int*>(m.factor->p);
  const double* lx = static_cast<const double*>(m.factor->x);
  for (int j = 0; j < m.n; ++j)
    if (!(lx[lp[j]] > 0) || !std::isfinite(lx[lp[j]])) return false;
  return true;
}

void SparseCholesky::MakeModifiable() {
  Impl& m = *impl_;
  if (!m.factor || m.factor->xtype == CHOLMOD_PATTERN) throw std::logic_error("SparseCholesky::MakeModifiable without a factor");
  if (!m.factor->is_super && !m.factor->is_ll) return;
  const SerialOpenMp serial(m.serial);
  if (!cholmod_change_factor(CHOLMOD_REAL, /*to_ll=*/0, /*to_super=*/0, /*to_packed=*/1, /*to_monotonic=*/1, m.factor, &m.common))
    throw std::runtime_error("CHOLMOD: conversion to a simplicial LDL' factor failed");
}

SupernodalFactorView SparseCholesky::supernodal_factor() const {
  const Impl& m = *impl_;
  SupernodalFactorView v;
  const cholmod_factor* f = m.factor;
  if (!f || !f->is_super || f->xtype != CHOLMOD_REAL || !f->is_ll) return v;
  v.n = m.n;
  v.nsuper = static_cast<int>(f->nsuper);
  v.super = static_cast<const int*>(f->super);
  v.pi = static_cast<const int*>(f->pi);
  v.px = static_cast<const int*>(f->px);
  v.rows = static_cast<const int*>(f->s);
  v.x = static_cast<const double*>(f->x);
  v.xsize = f->xsize;
  v.perm = m.perm.data();
  return v;
}

long SparseCholesky::factor_nonzeros() const {
  const cholmod_factor* f = impl_->factor;
  if (!f) return 0;
  if (f->is_super) return static_cast<long>(f->xsize);
  long nz = 0;
  const int* cnt = static_cast<const int*>(f->nz);
  for (size_t j = 0; j < f->n; ++j) nz += cnt[j];
  return nz;
}

double SparseCholesky::factor_flops() const { return impl_->flops; }

}  // namespace fastcal::linalg
