#include "calib/reduced_preconditioner.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fastcal::calib {

namespace {

// The position of J(r, c) in the compressed columns, or -1.
int Find(const std::vector<int>& col_ptr, const std::vector<int>& row_idx, int r, int c) {
  const auto first = row_idx.begin() + col_ptr[c], last = row_idx.begin() + col_ptr[c + 1];
  const auto it = std::lower_bound(first, last, r);
  return it == last || *it != r ? -1 : static_cast<int>(it - row_idx.begin());
}

linalg::SparseCholeskyOptions NestedDissection() {
  linalg::SparseCholeskyOptions o;
  o.ordering = linalg::SparseCholeskyOptions::Ordering::kNesdis;
  return o;
}

// An orthonormal basis [t1, t2, nrm] (columns) with nrm the given unit vector.
Eigen::Matrix3d BasisWithNormal(const Eigen::Vector3d& nrm) {
  int k = 0;
  for (int c = 1; c < 3; ++c)
    if (std::abs(nrm[c]) < std::abs(nrm[k])) k = c;
  const Eigen::Vector3d t1 = nrm.cross(Eigen::Vector3d::Unit(k)).normalized();
  Eigen::Matrix3d r;
  r.col(0) = t1;
  r.col(1) = nrm.cross(t1);
  r.col(2) = nrm;
  return r;
}

}  // namespace

ReducedPreconditioner::ReducedPreconditioner(const CoupledSystem& system, bool single_precision)
    : sys_(system), cholesky_(NestedDissection()), single_precision_(single_precision) {
  n_ = sys_.num_dofs();
  m_ = sys_.num_actuators();
  const int n = n_, m = m_;
  const std::vector<int>& cp = sys_.col_ptr();
  const std::vector<int>& ri = sys_.row_idx();
  dof_node_.assign(n, -1);
  dof_comp_.assign(n, -1);
  for (int i = 0; i < m; ++i)
    for (int k = 0; k < 3; ++k) dof_node_[sys_.node_dofs(i)[k]] = i, dof_comp_[sys_.node_dofs(i)[k]] = k;
  // The K block, full, by column.
  k_col_ptr_.assign(n + 1, 0);
  for (int c = 0; c < n; ++c) {
    for (int p = cp[c]; p < cp[c + 1]; ++p)
      if (ri[p] < n) k_row_idx_.push_back(ri[p]), k_from_.push_back(p);
    k_col_ptr_[c + 1] = static_cast<int>(k_row_idx_.size());
  }
  k_values_.assign(k_row_idx_.size(), 0.0);
  // The dofs of a dof's group: its net node's three, or itself.
  auto group = [&](int d) {
    std::vector<int> g;
    if (dof_node_[d] < 0)
      g.push_back(d);
    else
      g.assign(sys_.node_dofs(dof_node_[d]).begin(), sys_.node_dofs(dof_node_[d]).end());
    return g;
  };
  // A's lower pattern: every pair of dofs whose groups K couples.
  std::vector<std::vector<int>> cols(n);
  for (int c = 0; c < n; ++c)
    for (int p = k_col_ptr_[c]; p < k_col_ptr_[c + 1]; ++p) {
      const int r = k_row_idx_[p];
      for (const int a : group(r))
        for (const int b : group(c))
          if (a >= b) cols[b].push_back(a);
    }
  a_col_ptr_.assign(n + 1, 0);
  for (int c = 0; c < n; ++c) {
    std::sort(cols[c].begin(), cols[c].end());
    cols[c].erase(std::unique(cols[c].begin(), cols[c].end()), cols[c].end());
    a_row_idx_.insert(a_row_idx_.end(), cols[c].begin(), cols[c].end());
    a_col_ptr_[c + 1] = static_cast<int>(a_row_idx_.size());
  }
  a_values_.assign(a_row_idx_.size(), 0.0);
  // A(a, b) = sum over l in group(a), q in group(b) of R(l, a) K(l, q) R(q, b).
  term_begin_.assign(a_row_idx_.size() + 1, 0);
  for (int c = 0; c < n; ++c)
    for (int e = a_col_ptr_[c]; e < a_col_ptr_[c + 1]; ++e) {
      const int r = a_row_idx_[e];
      for (const int q : group(c))
        for (const int l : group(r)) {
          const int pos = Find(cp, ri, l, q);
          if (pos >= 0)
            terms_.push_back({pos, static_cast<signed char>(dof_comp_[l]), static_cast<signed char>(dof_comp_[q]),
                              static_cast<signed char>(dof_comp_[r]), static_cast<signed char>(dof_comp_[c])});
        }
      term_begin_[e + 1] = static_cast<int>(terms_.size());
    }
  a_diag_block_.assign(9 * static_cast<size_t>(m), -1);
  b_pos_.resize(m);
  g_pos_.resize(m);
  d_pos_.resize(m);
  for (int i = 0; i < m; ++i) {
    const auto& d = sys_.node_dofs(i);
    for (int k = 0; k < 3; ++k) {
      for (int l = 0; l < 3; ++l)
        if (d[k] >= d[l]) a_diag_block_[9 * i + 3 * k + l] = Find(a_col_ptr_, a_row_idx_, d[k], d[l]);
      b_pos_[i][k] = Find(cp, ri, d[k], n + i);
      g_pos_[i][k] = Find(cp, ri, n + i, d[k]);
      if (b_pos_[i][k] < 0 || g_pos_[i][k] < 0) throw std::logic_error("ReducedPreconditioner: the coupled pattern lacks a node's entries");
    }
    d_pos_[i] = Find(cp, ri, n + i, n + i);
    if (d_pos_[i] < 0) throw std::logic_error("ReducedPreconditioner: the coupled pattern lacks a condition's diagonal");
  }
  cholesky_.Analyze(n, a_col_ptr_, a_row_idx_);
  rot_.assign(m, Eigen::Matrix3d::Identity());
  normal_.assign(m, 0);
  g_norm_.assign(m, 0.0);
  beta_.assign(m, 0.0);
  d_.assign(m, 0.0);
  b_.assign(m, Eigen::Vector3d::Zero());
  g_.assign(m, Eigen::Vector3d::Zero());
}

bool ReducedPreconditioner::Factorize() {
  has_factor_ = false;
  const std::vector<double>& v = sys_.values();
  const int n = n_, m = m_;
  for (size_t p = 0; p < k_values_.size(); ++p) k_values_[p] = v[k_from_[p]];
  std::vector<char> decoupled(n, 0);  // the normal component of a normal-type node
  for (int i = 0; i < m; ++i) {
    for (int k = 0; k < 3; ++k) b_[i][k] = v[b_pos_[i][k]], g_[i][k] = v[g_pos_[i][k]];
    d_[i] = v[d_pos_[i]];
    normal_[i] = d_[i] == 0;
    rot_[i].setIdentity();
    if (!normal_[i]) continue;
    g_norm_[i] = g_[i].norm();
    if (!(g_norm_[i] > 0)) return false;
    rot_[i] = BasisWithNormal(g_[i] / g_norm_[i]);
    beta_[i] = b_[i].dot(rot_[i].col(2));
    // M keeps only the normal part of the stroke's pull: it must be most of it.
    if (!(std::abs(beta_[i]) >= 0.5 * b_[i].norm())) return false;
    decoupled[sys_.node_dofs(i)[2]] = 1;
  }
  for (int c = 0; c < n; ++c)
    for (int e = a_col_ptr_[c]; e < a_col_ptr_[c + 1]; ++e) {
      const int r = a_row_idx_[e];
      if (decoupled[r] || decoupled[c]) {
        a_values_[e] = r == c ? 1.0 : 0.0;
        continue;
      }
      const int nr = dof_node_[r], nc = dof_node_[c];
      double sum = 0;
      for (int t = term_begin_[e]; t < term_begin_[e + 1]; ++t) {
        const Term& tm = terms_[t];
        const double left = nr < 0 ? 1.0 : rot_[nr](tm.k, tm.kr);
        const double right = nc < 0 ? 1.0 : rot_[nc](tm.l, tm.lc);
        sum += left * v[tm.pos] * right;
      }
      a_values_[e] = sum;
    }
  // Eliminated rows: ds_i = (c_i - G_i du_i) / D_ii puts -b_i G_i^T / D_ii into node
  // i's block; its symmetric part goes into A.
  for (int i = 0; i < m; ++i) {
    if (normal_[i]) continue;
    const Eigen::Matrix3d s = -(b_[i] * g_[i].transpose() + g_[i] * b_[i].transpose()) / (2 * d_[i]);
    for (int k = 0; k < 3; ++k)
      for (int l = 0; l < 3; ++l)
        if (a_diag_block_[9 * i + 3 * k + l] >= 0) a_values_[a_diag_block_[9 * i + 3 * k + l]] += s(k, l);
  }
  if (!cholesky_.Factorize(a_values_)) return false;
  if (single_precision_)
    rounded_.Assign(cholesky_);
  else
    rounded_.Invalidate();
  has_factor_ = true;
  return true;
}

void ReducedPreconditioner::KTimes(const Eigen::VectorXd& x, Eigen::VectorXd* y_out) const {
  Eigen::VectorXd& y = *y_out;
  y.setZero(n_);
  for (int c = 0; c < n_; ++c) {
    const double xc = x[c];
    if (xc == 0) continue;
    for (int p = k_col_ptr_[c]; p < k_col_ptr_[c + 1]; ++p) y[k_row_idx_[p]] += k_values_[p] * xc;
  }
}

void ReducedPreconditioner::Solve(const Eigen::VectorXd& r, Eigen::VectorXd* z_out) const {
  if (!has_factor_) throw std::logic_error("ReducedPreconditioner::Solve without a factorisation");
  const int n = n_, m = m_;
  Eigen::VectorXd& z = *z_out;
  z.resize(n + m);
  h_ = r.head(n);
  q_.setZero(n);
  for (int i = 0; i < m; ++i) {
    const auto& d = sys_.node_dofs(i);
    const double rc = r[n + i];
    if (normal_[i]) {
      const Eigen::Vector3d qi = rot_[i].col(2) * (rc / g_norm_[i]);
      for (int k = 0; k < 3; ++k) q_[d[k]] = qi[k];
    } else {
      for (int k = 0; k < 3; ++k) h_[d[k]] -= b_[i][k] * rc / d_[i];
    }
  }
  KTimes(q_, &kq_);
  h_ -= kq_;
  // The right-hand side in the rotated components.
  y_ = h_;
  for (int i = 0; i < m; ++i) {
    const auto& d = sys_.node_dofs(i);
    const Eigen::Vector3d hi(h_[d[0]], h_[d[1]], h_[d[2]]);
    Eigen::Vector3d fi = rot_[i].transpose() * hi;
    if (normal_[i]) fi[2] = 0;
    for (int k = 0; k < 3; ++k) y_[d[k]] = fi[k];
  }
  if (rounded_.valid())
    rounded_.Solve(y_.data(), y_.data());
  else
    cholesky_.Solve(y_.data(), y_.data());
  Eigen::Ref<Eigen::VectorXd> du = z.head(n);
  du = y_;
  for (int i = 0; i < m; ++i) {
    const auto& d = sys_.node_dofs(i);
    Eigen::Vector3d yi(y_[d[0]], y_[d[1]], y_[d[2]]);
    if (normal_[i]) yi[2] = 0;
    const Eigen::Vector3d dui = rot_[i] * yi;
    for (int k = 0; k < 3; ++k) du[d[k]] = dui[k] + q_[d[k]];
  }
  ku_.resize(n);
  KTimes(z.head(n), &ku_);
  for (int i = 0; i < m; ++i) {
    const auto& d = sys_.node_dofs(i);
    const Eigen::Vector3d dui(du[d[0]], du[d[1]], du[d[2]]);
    if (normal_[i]) {
      const Eigen::Vector3d res(r[d[0]] - ku_[d[0]], r[d[1]] - ku_[d[1]], r[d[2]] - ku_[d[2]]);
      z[n + i] = rot_[i].col(2).dot(res) / beta_[i];
    } else {
      z[n + i] = (r[n + i] - g_[i].dot(dui)) / d_[i];
    }
  }
}

}  // namespace fastcal::calib
