#include "linalg/sparse_lu.h"

#include <umfpack.h>

#include <stdexcept>
#include <string>

namespace fastcal::linalg {

struct SparseLU::Impl {
  int n = 0;
  const std::vector<int>* col_ptr = nullptr;
  const std::vector<int>* row_idx = nullptr;
  void* symbolic = nullptr;
  void* numeric = nullptr;
  double control[UMFPACK_CONTROL];
  mutable std::vector<int> wi;
  mutable std::vector<double> w;
  Impl() {
    umfpack_di_defaults(control);
    control[UMFPACK_IRSTEP] = 0;
  }
  ~Impl() {
    if (numeric) umfpack_di_free_numeric(&numeric);
    if (symbolic) umfpack_di_free_symbolic(&symbolic);
  }
};

SparseLU::SparseLU() : impl_(std::make_unique<Impl>()) {}
SparseLU::~SparseLU() = default;

void SparseLU::Analyze(int n, const std::vector<int>& col_ptr, const std::vector<int>& row_idx, const std::vector<double>& values) {
  Impl& m = *impl_;
  if (m.numeric) umfpack_di_free_numeric(&m.numeric);
  if (m.symbolic) umfpack_di_free_symbolic(&m.symbolic);
  m.numeric = m.symbolic = nullptr;
  m.n = n;
  m.col_ptr = &col_ptr;
  m.row_idx = &row_idx;
  m.wi.assign(n, 0);
  m.w.assign(5 * static_cast<size_t>(n), 0.0);
  double info[UMFPACK_INFO];
  const int status = umfpack_di_symbolic(n, n, col_ptr.data(), row_idx.data(), values.data(), &m.symbolic, m.control, info);
  if (status != UMFPACK_OK) throw std::runtime_error("UMFPACK symbolic analysis failed (status " + std::to_string(status) + ")");
}

bool SparseLU::analysed() const { return impl_->symbolic != nullptr; }
bool SparseLU::has_factor() const { return impl_->numeric != nullptr; }

void SparseLU::Clear() {
  if (impl_->numeric) umfpack_di_free_numeric(&impl_->numeric);
  impl_->numeric = nullptr;
}

bool SparseLU::Factorize(const std::vector<double>& values) {
  Impl& m = *impl_;
  if (!m.symbolic) throw std::logic_error("SparseLU::Factorize before Analyze");
  Clear();
  double info[UMFPACK_INFO];
  const int status = umfpack_di_numeric(m.col_ptr->data(), m.row_idx->data(), values.data(), m.symbolic, &m.numeric, m.control, info);
  if (status != UMFPACK_OK) {
    Clear();
    return false;
  }
  return true;
}

void SparseLU::Solve(const Eigen::VectorXd& b, Eigen::VectorXd* x) const {
  const Impl& m = *impl_;
  if (!m.numeric) throw std::logic_error("SparseLU::Solve without a factorisation");
  x->resize(m.n);
  double info[UMFPACK_INFO];
  // Ax is only read by iterative refinement, which is off.
  const int status = umfpack_di_wsolve(UMFPACK_A, m.col_ptr->data(), m.row_idx->data(), nullptr, x->data(), b.data(), m.numeric,
                                       const_cast<double*>(m.control), info, m.wi.data(), m.w.data());
  if (status != UMFPACK_OK) throw std::runtime_error("UMFPACK solve failed (status " + std::to_string(status) + ")");
}

}  // namespace fastcal::linalg
