// A preconditioner of the calibration's coupled Jacobian J = [K B; G D]
// (calib/coupled_system.h) that needs only a sparse Cholesky factorisation with the
// tangent's sparsity, instead of an LU of the whole coupled system.
//
// Each actuator's condition row i has one of two forms in J:
//   normal type (D_ii = 0: tracking, a held main cable's two ends): the row fixes the
//     component of node i's displacement along n_i = G_i / |G_i| (the target's normal
//     for a tracking node; the row's entries at other nodes, a held cable's far end,
//     are left out here);
//   eliminated type (D_ii != 0: tension and stroke limits): the row gives the stroke
//     change, ds_i = (c_i - G_i du_i) / D_ii.
// Node i's unknowns are written in the rotated basis R_i = [t1, t2, n_i] (normal type;
// R_i = I otherwise). M is J with each normal-type stroke column b_i (the down cable's
// pull on node i, -k_bb a_i) replaced by its normal part (b_i . n_i) n_i and the
// eliminated rows' rank-1 terms -b_i G_i / D_ii in the node block symmetrised; then
// M^-1 is exact and costs one solve with the Cholesky factor of the symmetric
//   A = R^T K R, normal components of normal-type nodes decoupled (identity),
// plus two products with K. The tangential part of b_i that M leaves out is small
// (the down cable runs close to the target's normal), so GMRES on J with M converges
// in about as many iterations as with an LU of J itself. A is positive definite
// where K is on the tangential subspace and no row is eliminated; the eliminated rows'
// symmetrised terms could break that (Factorize then returns false).
//
// The factor's pattern is that of K (node blocks), analysed once (nested dissection);
// the numeric factor is kept in a single-precision copy (linalg/rounded_factor.h) for
// the solves. Deterministic: no threading, a fixed operation order.
#pragma once

#include "calib/coupled_system.h"
#include "linalg/rounded_factor.h"
#include "linalg/sparse_cholesky.h"

#include <Eigen/Core>

#include <array>
#include <vector>

namespace fastcal::calib {

class ReducedPreconditioner {
 public:
  // Analyses the pattern of `system`'s K block (the system must outlive this object).
  // single_precision: solve with a single-precision copy of the factor (half the
  // memory traffic; agrees with the double solve to ~kappa 1e-7); false: CHOLMOD's
  // double factor (used by the tests to check that M^-1 is M's exact inverse).
  explicit ReducedPreconditioner(const CoupledSystem& system, bool single_precision = true);

  // Builds M from the system's current Jacobian values (CoupledSystem::values()) and
  // factorises it. False if A is not positive definite or a normal-type node's stroke
  // does not move it along n_i (|b_i . n_i| tiny): then has_factor() is false and the
  // caller needs another preconditioner.
  bool Factorize();
  bool has_factor() const { return has_factor_; }
  void Clear() { has_factor_ = false; }
  // z = M^-1 r (sizes n + m), with M of the last successful Factorize.
  void Solve(const Eigen::VectorXd& r, Eigen::VectorXd* z) const;
  // Nonzeros of the Cholesky factor of A (for reports).
  long factor_nonzeros() const { return cholesky_.factor_nonzeros(); }

 private:
  // y = K0 x over the first n rows and columns, K0 the K block at the last Factorize.
  void KTimes(const Eigen::VectorXd& x, Eigen::VectorXd* y) const;
  const CoupledSystem& sys_;
  int n_ = 0, m_ = 0;
  // A's lower triangle (dof numbering; node i's rotated components at its dofs).
  std::vector<int> a_col_ptr_, a_row_idx_;
  std::vector<double> a_values_;
  // Per entry of A: the J entries it sums (positions in values()) and which components.
  std::vector<int> term_begin_;
  struct Term {
    int pos;             // in J's values
    signed char k, l;    // component of the row's node (0..2, -1: not a net node), of the column's
    signed char kr, lc;  // A's row component, column component
  };
  std::vector<Term> terms_;
  std::vector<int> a_diag_block_;  // per net node: positions in a_values_ of its lower 3x3 block (-1 above)
  std::vector<int> dof_node_;      // per dof: its net node or -1
  std::vector<int> dof_comp_;      // per dof: its component 0..2 or -1
  // Positions in J of b_i = J(dof(i,:), n+i), G_i = J(n+i, dof(i,:)) and D_ii.
  std::vector<std::array<int, 3>> b_pos_, g_pos_;
  std::vector<int> d_pos_;
  // The K block of J at the last Factorize: compressed columns over the first n.
  std::vector<int> k_col_ptr_, k_row_idx_, k_from_;
  std::vector<double> k_values_;
  // Per node at the last Factorize.
  std::vector<Eigen::Matrix3d> rot_;  // R_i
  std::vector<char> normal_;          // normal type
  std::vector<double> g_norm_, beta_, d_;
  std::vector<Eigen::Vector3d> b_, g_;
  linalg::SparseCholesky cholesky_;
  linalg::RoundedFactor rounded_;
  bool single_precision_ = true;
  bool has_factor_ = false;
  mutable Eigen::VectorXd h_, q_, kq_, y_, ku_;
};

}  // namespace fastcal::calib
