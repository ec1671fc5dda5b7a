#include "fem/sparse_cholesky.h"

#include <cholmod.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <numeric>
#include <stdexcept>

namespace fastcal::fem {

bool SparseCholeskyOptions::Check(std::string* why) const {
  const int o = static_cast<int>(ordering);
  if (o < 0 || o > static_cast<int>(Ordering::kNesdis)) {
    if (why) *why = "ordering must be one of kAuto, kAmd, kMetis, kNesdis (is " + std::to_string(o) + ")";
    return false;
  }
  return true;
}

namespace {

// While alive, parallel regions opened by the calling thread run with one thread.
// max-active-levels is a per-task ICV: other threads are not affected.
class SerialOpenMp {
 public:
  explicit SerialOpenMp(bool on) : on_(on) {
    if (on_) saved_ = omp_get_max_active_levels(), omp_set_max_active_levels(0);
  }
  ~SerialOpenMp() {
    if (on_) omp_set_max_active_levels(saved_);
  }
  SerialOpenMp(const SerialOpenMp&) = delete;
  SerialOpenMp& operator=(const SerialOpenMp&) = delete;

 private:
  bool on_;
  int saved_ = 0;
};

}  // namespace

struct SparseCholesky::Impl {
  cholmod_common common;
  cholmod_sparse a;  // wraps the caller's arrays; never freed by CHOLMOD
  cholmod_factor* factor = nullptr;
  cholmod_factor* symbolic = nullptr;  // the analysis, to return to after a conversion to LDL'
  // Reused by cholmod_solve2: solution and workspace.
  cholmod_dense* x = nullptr;
  cholmod_dense* y = nullptr;
  cholmod_dense* e = nullptr;
  std::vector<double> values;
  std::vector<int> inverse_perm;  // original row -> row of the permuted matrix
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
    case SparseCholeskyOptions::Ordering::kAuto: break;
    case SparseCholeskyOptions::Ordering::kAmd: c.nmethods = 1, c.method[0].ordering = CHOLMOD_AMD; break;
    case SparseCholeskyOptions::Ordering::kMetis: c.nmethods = 1, c.method[0].ordering = CHOLMOD_METIS; break;
    case SparseCholeskyOptions::Ordering::kNesdis: c.nmethods = 1, c.method[0].ordering = CHOLMOD_NESDIS; break;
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
  m.values.assign(row_idx.size(), 0.0);
  cholmod_sparse& a = m.a;
  a.nrow = a.ncol = static_cast<size_t>(n);
  a.nzmax = row_idx.size();
  a.p = const_cast<int*>(col_ptr.data());
  a.i = const_cast<int*>(row_idx.data());
  a.x = m.values.data();
  a.stype = -1;  // lower triangle stored
  a.itype = CHOLMOD_INT;
  a.xtype = CHOLMOD_REAL;
  a.dtype = CHOLMOD_DOUBLE;
  a.sorted = 1;
  a.packed = 1;
  const SerialOpenMp serial(m.serial);
  m.factor = cholmod_analyze(&a, &m.common);
  if (!m.factor || m.common.status < CHOLMOD_OK) throw std::runtime_error("CHOLMOD analysis failed");
  m.flops = m.common.fl;
  m.symbolic = cholmod_copy_factor(m.factor, &m.common);
  if (!m.symbolic) throw std::runtime_error("CHOLMOD: out of memory copying the analysis");
  m.inverse_perm.assign(n, 0);
  const int* perm = static_cast<const int*>(m.factor->Perm);
  for (int k = 0; k < n; ++k) m.inverse_perm[perm[k]] = k;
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
  std::memcpy(m.values.data(), values.data(), values.size() * sizeof(double));
  ++num_factorizations_;
  const SerialOpenMp serial(m.serial);
  double beta[2] = {shift, 0.0};
  const int ok = shift != 0.0 ? cholmod_factorize_p(&m.a, beta, nullptr, 0, m.factor, &m.common)
                              : cholmod_factorize(&m.a, m.factor, &m.common);
  return ok && m.common.status == CHOLMOD_OK && m.factor->minor == m.factor->n;
}

void SparseCholesky::Solve(const double* b, double* x) const {
  Impl& m = *impl_;
  cholmod_dense bd;
  std::memset(&bd, 0, sizeof(bd));
  bd.nrow = static_cast<size_t>(m.n);
  bd.ncol = 1;
  bd.nzmax = bd.nrow;
  bd.d = bd.nrow;
  bd.x = const_cast<double*>(b);
  bd.xtype = CHOLMOD_REAL;
  bd.dtype = CHOLMOD_DOUBLE;
  const SerialOpenMp serial(m.serial);
  if (!cholmod_solve2(CHOLMOD_A, m.factor, &bd, nullptr, &m.x, nullptr, &m.y, &m.e, &m.common))
    throw std::runtime_error("CHOLMOD solve failed");
  std::memcpy(x, m.x->x, sizeof(double) * m.n);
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
  cholmod_sparse* c = cholmod_allocate_sparse(m.n, columns.size(), nnz, /*sorted=*/1, /*packed=*/1, /*stype=*/0,
                                              CHOLMOD_REAL, &m.common);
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
  if (!cholmod_change_factor(CHOLMOD_REAL, /*to_ll=*/0, /*to_super=*/0, /*to_packed=*/1, /*to_monotonic=*/1, m.factor,
                             &m.common))
    throw std::runtime_error("CHOLMOD: conversion to a simplicial LDL' factor failed");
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

}  // namespace fastcal::fem
